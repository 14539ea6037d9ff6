"""cocotb testbench of the AXI4-Stream top (``hshade_axis``) with
cocotbext-axi: an ``AxiStreamSource`` sends each case's command words (with
random gaps), two ``AxiStreamSink`` take the fragments and the read-out
(with random ``tready`` pauses), and every fragment (one packet each) and
every READ_OUT's read-out (one packet each, ended by ``tlast``, as a DMA
would take it) are compared, byte for byte, with the model's.

The pytest wrapper (``tests/test_axis.py``) writes the cases to the JSON
file named by ``HSHADE_COCOTB_CASE``: ``{"cases": [{"name", "packets": [hex
bytes, ...], "fragments": [hex bytes, ...], "frames": [hex bytes, ...], "errors": n,
"expect_mismatch": bool}, ...], "gap", "stall", "seed", "cmd_errors_offset"}``.
A case marked ``expect_mismatch`` (a corrupted word, checked against the
frame it was meant to draw) must fail the comparison; its first mismatch is
logged.
"""

import json
import logging
import os
import random
import warnings

import cocotb
from cocotb.clock import Clock
from cocotb.triggers import ClockCycles, RisingEdge, SimTimeoutError, with_timeout
from cocotbext.axi import AxiStreamBus, AxiStreamFrame, AxiStreamSink, AxiStreamSource

# cocotbext-axi (0.1.28) uses cocotb APIs that cocotb 2.1 deprecates
# (setimmediatevalue, value_change triggers); the suite runs with warnings
# as errors, so the ones raised from cocotbext's own code are let through
warnings.filterwarnings("ignore", category=DeprecationWarning, module=r"cocotbext\.")


def _pauses(rng, probability):
    while True:
        yield rng.random() < probability


def _first_frame_mismatch(case, got_frames):
    """The first read-out packet unlike the model's, with its first byte."""
    for k, (got, want) in enumerate(zip(got_frames, case["frames"])):
        got, want = bytes(got.tdata), bytes.fromhex(want)
        if got != want:
            at = next((i for i, (g, w) in enumerate(zip(got, want)) if g != w), min(len(got), len(want)))
            return (f"{case['name']}: read-out {k} ({len(got)} bytes, the model's {len(want)}) "
                    f"differs from byte {at}")
    return None


async def _run_case(dut, case, config, rng, source, frags, frame):
    """Send the case's packets; return the first mismatch (text) or None."""
    for packet in case["packets"]:
        await source.send(AxiStreamFrame(bytes.fromhex(packet)))
    await source.wait()
    # a read-out is one packet: the sink returns it only at its tlast, so a
    # READ_OUT ending without one times out here. The last read-out is the
    # last output; then the fragments still in the serializer leave.
    got_frames = []
    for k, want in enumerate(case["frames"]):
        timeout = 100 * (500 + 10 * len(case["fragments"]) + 4 * len(bytes.fromhex(want)))
        try:
            got_frames.append(await with_timeout(frame.recv(), timeout, "ns"))
        except SimTimeoutError:
            return f"{case['name']}: read-out {k} of {len(case['frames'])} never ended (no tlast)"
    await ClockCycles(dut.clk, 200)
    got = []
    while not frags.empty():
        got.append(bytes(frags.recv_nowait().tdata))
    mismatch = None
    for k, want in enumerate(case["fragments"]):
        if k >= len(got):
            mismatch = f"{case['name']}: {len(got)} fragments, the model's {len(case['fragments'])}"
            break
        if got[k] != bytes.fromhex(want):
            mismatch = f"{case['name']}: fragment {k} is {got[k].hex()}, the model's {want}"
            break
    if mismatch is None and len(got) > len(case["fragments"]):
        mismatch = f"{case['name']}: {len(got)} fragments, the model's {len(case['fragments'])}"
    if mismatch is None:
        mismatch = _first_frame_mismatch(case, got_frames)
    if mismatch is None and not frame.empty():
        mismatch = f"{case['name']}: a read-out beyond the model's {len(case['frames'])}"
    errors = (int(dut.status.value) >> config["cmd_errors_offset"]) & 0xFFFFFFFF
    assert errors == case["errors"], f"{case['name']}: status.cmd_errors is {errors}"
    return mismatch


@cocotb.test()
async def axis_frames(dut):
    with open(os.environ["HSHADE_COCOTB_CASE"]) as f:
        config = json.load(f)
    rng = random.Random(config["seed"])
    cocotb.start_soon(Clock(dut.clk, 10, unit="ns").start())
    source = AxiStreamSource(AxiStreamBus.from_prefix(dut, "s_axis_cmd"), dut.clk, dut.rst)
    frags = AxiStreamSink(AxiStreamBus.from_prefix(dut, "m_axis_frag"), dut.clk, dut.rst)
    frame = AxiStreamSink(AxiStreamBus.from_prefix(dut, "m_axis_frame"), dut.clk, dut.rst)
    for port in (source, frags, frame):
        port.log.setLevel(logging.WARNING)     # not a line per packet
    source.set_pause_generator(_pauses(random.Random(rng.random()), config["gap"]))
    frags.set_pause_generator(_pauses(random.Random(rng.random()), config["stall"]))
    frame.set_pause_generator(_pauses(random.Random(rng.random()), config["stall"]))
    for case in config["cases"]:
        # each case from reset: its counters from zero
        dut.rst.value = 1
        await ClockCycles(dut.clk, 4)
        dut.rst.value = 0
        await RisingEdge(dut.clk)
        mismatch = await _run_case(dut, case, config, rng, source, frags, frame)
        if case.get("expect_mismatch"):
            assert mismatch is not None, f"{case['name']}: a corrupted word went unnoticed"
            dut._log.info("as expected, the corrupted stream fails: %s", mismatch)
        else:
            assert mismatch is None, mismatch
