"""cocotb testbench of the generated shading-module Verilog.

It drives the ports of ``hshade_shader`` directly with a command stream and
checks every fragment (raw payload, in order) against the model's, which the
pytest wrapper (``tests/test_cocotb.py``) writes to the JSON file named by
``HSHADE_COCOTB_CASE``: ``{"commands": [hex, ...], "fragments": [hex, ...],
"stall": p, "seed": s}``. A user who edits or wraps the Verilog can rerun it
with their own sources.
"""

import json
import os
import random

import cocotb
from cocotb.clock import Clock
from cocotb.triggers import FallingEdge, ReadOnly, RisingEdge


@cocotb.test()
async def shade_frame(dut):
    with open(os.environ["HSHADE_COCOTB_CASE"]) as f:
        case = json.load(f)
    commands = [int(c, 16) for c in case["commands"]]
    expected = [int(c, 16) for c in case["fragments"]]
    rng = random.Random(case.get("seed", 0))
    stall = case.get("stall", 0.0)

    cocotb.start_soon(Clock(dut.clk, 10, unit="ns").start())
    dut.rst.value = 1
    dut.cmd__valid.value = 0
    dut.frag__ready.value = 0
    dut.frame__ready.value = 1
    for _ in range(4):
        await RisingEdge(dut.clk)
    await FallingEdge(dut.clk)
    dut.rst.value = 0

    sent, got, cycle = 0, [], 0
    limit = 2000 + 200 * len(commands) + 8 * len(expected)
    while True:
        await FallingEdge(dut.clk)
        offer = sent < len(commands)
        dut.cmd__valid.value = int(offer)
        if offer:
            dut.cmd__payload.value = commands[sent]
        ready = rng.random() >= stall
        dut.frag__ready.value = int(ready)
        await ReadOnly()
        f_valid = int(dut.frag__valid.value)
        if f_valid and ready:
            raw = int(dut.frag__payload.value)
            k = len(got)
            assert k < len(expected), f"cycle {cycle}: an extra fragment {raw:#x}"
            assert raw == expected[k], (f"cycle {cycle}: fragment {k} is {raw:#x}, "
                                        f"the model's is {expected[k]:#x}")
            got.append(raw)
        if offer and int(dut.cmd__ready.value):
            sent += 1
        busy = int(dut.status.value) & 1
        if sent == len(commands) and not f_valid and not busy and len(got) == len(expected):
            break
        cycle += 1
        assert cycle < limit, f"timeout: {sent} commands in, {len(got)} fragments out"
    dut._log.info(f"{len(got)} fragments match the model in {cycle} cycles")
