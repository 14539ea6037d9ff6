"""The generated Verilog of each log-space unit in a second simulator,
Verilator, against the model: the same stimulus as the Amaranth-simulator
tests, with random gaps and stalls, and the same latency."""

import numpy as np
import pytest

from hshade.sim.engines.harness import compare
from hshade.sim.engines.verilator import run_verilated
from hshade.sim.flow.verilog import to_verilog

from arith_cases import (log2_case, exp2_case, divider_case, power_case, divider_operands,
                         power_operands)


CASES = {
    "log2": lambda: log2_case(np.arange(1 << 16)),
    "exp2": lambda: exp2_case(np.arange(-(1 << 15), 1 << 15)),
    "divider": lambda: divider_case(*divider_operands()),
    "power": lambda: power_case(*power_operands()),
}


@pytest.mark.parametrize("unit", CASES)
def test_verilated_unit_matches_model(unit):
    dut, inputs, expected = CASES[unit]()
    text = to_verilog(dut, name=unit)
    shapes = dict(in_shape=dut.i.payload.shape(), out_shape=dut.o.payload.shape())
    run = run_verilated(text, top=unit, items=inputs, gap=0.25, stall=0.25, seed=7, **shapes)
    compare(f"verilated {unit}", inputs, expected, run)
    # full rate: one result per cycle, after the same latency as in Amaranth
    run = run_verilated(text, top=unit, items=inputs[:1000], **shapes)
    compare(f"verilated {unit} full rate", inputs, expected[:1000], run)
    assert set(run.latencies) == {dut.latency}
