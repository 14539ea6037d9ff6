"""The log-space units, RTL against model, bit for bit.

log2 and exp2: every input of the 16-bit domain. Divider and power: a
fixed-seed random set of 20,000 operand pairs plus the edge cases. All with
random input gaps and output stalls; the harness also checks that a stalled
output holds.
"""

import numpy as np
import pytest

from amaranth.hdl import unsigned
from amaranth.lib.data import StructLayout

from hshade.formats import Log2Config
from hshade.hdl.log2 import LOG2_LATENCY, Log2Unit, log2_datapath
from hshade.hdl.pipeline import StreamPipeline
from hshade.hdl.power import PowerUnit
from hshade.model.log2 import log2
from hshade.sim.engines.harness import cosim, run_stream

from arith_cases import (log2_case, exp2_case, divider_case, power_case, divider_operands,
                         power_operands, records)


def test_log2_exhaustive():
    cosim(*log2_case(np.arange(1 << 16)), name="log2", seed=11)


class _ClampedLog2(StreamPipeline):
    """log2_datapath with its clamp inputs: ``x`` stands for 0 when
    ``under``, for the largest input when ``over``."""
    def __init__(self):
        self.cfg = Log2Config()
        super().__init__(StructLayout({"x": unsigned(self.cfg.width), "over": 1, "under": 1}),
                         Log2Unit.out_layout(self.cfg))

    latency = LOG2_LATENCY

    def datapath(self, stage, p):
        value, zero = log2_datapath(self.cfg, stage, p.x, over=p.over, under=p.under)
        return {"value": value, "zero": zero}


def test_log2_clamped_inputs():
    """Seeded random x, each with ``over`` (the largest input's log2), with
    ``under`` (the zero flag) or with neither (x's own), plus x = 0 and the
    largest x with each flag."""
    rng = np.random.default_rng(14)
    top = (1 << 16) - 1
    xs = np.concatenate([[0, top, 0, top, 0, top], rng.integers(0, top + 1, 3000)])
    flags = np.concatenate([[0, 0, 1, 1, 2, 2], rng.integers(0, 3, 3000)])   # none, over, under
    over, under = flags == 1, flags == 2
    seen = np.where(under, 0, np.where(over, top, xs))
    value, zero = log2(seen)
    inputs = [{"x": int(x), "over": int(o), "under": int(u)} for x, o, u in zip(xs, over, under)]
    cosim(_ClampedLog2(), inputs, records(value=value, zero=zero), name="clamped log2", seed=14)


def test_exp2_exhaustive():
    cosim(*exp2_case(np.arange(-(1 << 15), 1 << 15)), name="exp2", seed=12)


def test_divider_random_and_edges():
    cosim(*divider_case(*divider_operands()), name="divider", seed=13)


def test_divider_wide_dividend():
    """The set-up's divider: a 24-bit |A|, whose bits above a DSP block's 18
    are multiplied in logic (hdl.divider), with every high bit pattern at
    the edges."""
    from dataclasses import asdict
    from hshade.formats import RasterConfig
    params = asdict(RasterConfig().divider)
    rng = np.random.default_rng(6)
    edges = [0, 1, (1 << 18) - 1, 1 << 18, (1 << 18) + 1, (1 << 23), (1 << 24) - 1]
    edges += [h << 18 | low for h in range(64) for low in (0, (1 << 18) - 1)]
    b_max = (1 << params["b_width"]) - 1
    a = np.concatenate([edges, rng.integers(0, 1 << 24, 3000)])
    b = np.concatenate([rng.integers(1, b_max + 1, len(edges)), rng.integers(0, b_max + 1, 3000)])
    cosim(*divider_case(a, b, **params), name="divider_u24", seed=15)


def test_divider_unsigned_narrow():
    rng = np.random.default_rng(5)
    a, b = rng.integers(0, 256, 3000), rng.integers(0, 64, 3000)
    cosim(*divider_case(a, b, a_width=8, b_width=6, a_signed=False, table_size=16),
          name="divider_u8", seed=14)


def test_power_random_and_edges():
    cosim(*power_case(*power_operands()), name="power", seed=15)


UNIT_CASES = {
    "log2": lambda: log2_case(np.arange(0, 1 << 16, 97)),
    "exp2": lambda: exp2_case(np.arange(-(1 << 15), 1 << 15, 89)),
    "divider": lambda: divider_case(*(v[:600] for v in divider_operands())),
    "power": lambda: power_case(*(v[:600] for v in power_operands())),
}


@pytest.mark.parametrize("unit", UNIT_CASES)
def test_latency_and_full_rate(unit):
    """With no gaps and no stalls, one result per cycle after ``latency``."""
    dut, inputs, expected = UNIT_CASES[unit]()
    run = cosim(dut, inputs, expected, name=f"{unit}_rate", gap=0, stall=0)
    assert set(run.latencies) == {dut.latency}
    assert run.in_cycles == list(range(len(inputs)))
    assert dut.initiation_interval == 1


@pytest.mark.parametrize("unit", UNIT_CASES)
def test_heavy_stall_loses_and_duplicates_nothing(unit):
    """Ready low 80% of the time: the same items, in order, none twice.

    The harness fails if a stalled output's payload changes or its valid
    drops; :func:`cosim` fails on any missing, extra or reordered item.
    """
    dut, inputs, expected = UNIT_CASES[unit]()
    run = cosim(dut, inputs, expected, name=f"{unit}_stall", gap=0.1, stall=0.8, seed=3)
    assert len(run.outputs) == len(inputs)
    assert max(run.latencies) > dut.latency   # the stalls did hold items back


def test_no_output_without_input():
    dut = PowerUnit()
    run = run_stream(dut, [], name="idle")
    assert run.outputs == []


def test_power_narrow_log():
    """With few log fraction bits the scaling needs no split multiplier."""
    from hshade.formats import PowerConfig
    from hshade.model.power import power
    from hshade.sim.engines.harness import records
    x, n = (v[:800] for v in power_operands(seed=4))
    cfg = PowerConfig(log_frac=12)
    cosim(PowerUnit(log_frac=12), records(x=x, n=n), [int(p) for p in power(x, n, cfg)],
          name="power_log12", seed=16)


def test_floor_at_min_every_value_of_its_domain():
    """The top-bits test of :func:`hshade.hdl.arith.floor_at_min` against
    its model, for every 10-bit value below the 6-bit maximum (the boundary
    -32 and -33 among them)."""
    from amaranth.hdl import Module, Signal, signed
    from amaranth.sim import Simulator
    from hshade.hdl.arith import floor_at_min as rtl_floor
    from hshade.model.arith import floor_at_min as model_floor
    values = np.arange(-512, 32)
    m = Module()
    value, out = Signal(signed(10)), Signal(signed(6))
    m.d.comb += out.eq(rtl_floor(value, 6))
    seen = []

    async def bench(ctx):
        for v in values:
            ctx.set(value, int(v))
            seen.append(ctx.get(out))
    sim = Simulator(m)
    sim.add_testbench(bench)
    sim.run()
    np.testing.assert_array_equal(seen, model_floor(values, 6))
    assert model_floor(-33, 6) == -32 and model_floor(-32, 6) == -32
    with pytest.raises(ValueError, match="6 bits"):
        model_floor(32, 6)
