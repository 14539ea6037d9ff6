"""The register slice: every item out once and in order under random gaps
and stalls, one per cycle at full rate, latency 1, and ``i.ready`` a
register (no combinational path from ``o.ready``)."""

import random

import pytest
from amaranth.lib.data import StructLayout
from amaranth.sim import Simulator

from hshade.hdl.skid import SkidBuffer
from hshade.sim.engines.harness import run_stream

LAYOUT = StructLayout({"a": 12, "b": 5})


def _items(n, seed):
    rng = random.Random(seed)
    return [{"a": rng.randrange(1 << 12), "b": rng.randrange(32)} for _ in range(n)]


@pytest.mark.parametrize("gap,stall,seed", [(0.0, 0.0, 1), (0.3, 0.0, 2), (0.0, 0.5, 3),
                                            (0.4, 0.4, 4), (0.1, 0.9, 5)])
def test_every_item_once_in_order(gap, stall, seed):
    items = _items(400, seed)
    run = run_stream(SkidBuffer(shape=LAYOUT), items, gap=gap, stall=stall, seed=seed,
                     extra_cycles=20, name=f"skid_{seed}")
    assert run.outputs == items


def test_full_rate_and_latency():
    dut = SkidBuffer(shape=LAYOUT)
    items = _items(100, 7)
    run = run_stream(dut, items, name="skid_rate")
    assert run.outputs == items
    assert set(run.latencies) == {dut.latency}
    assert run.in_cycles == list(range(run.in_cycles[0], run.in_cycles[0] + len(items)))


def test_half_rate_consumer():
    """Behind a consumer taking one item every 2 cycles (the light unit),
    the slice passes one item every 2 cycles."""
    items = _items(60, 8)
    run = run_stream(SkidBuffer(shape=LAYOUT), items, ready_every=2, name="skid_half")
    assert run.outputs == items
    gaps = {b - a for a, b in zip(run.out_cycles, run.out_cycles[1:])}
    assert gaps == {2}


def test_ready_is_registered():
    """Changing ``o.ready`` alone, between clock edges, never changes
    ``i.ready``."""
    dut = SkidBuffer(shape=8)
    sim = Simulator(dut)
    sim.add_clock(1e-6)
    seen = []

    async def bench(ctx):
        rng = random.Random(9)
        for _ in range(200):
            ctx.set(dut.i.valid, rng.random() < 0.7)
            ctx.set(dut.i.payload, rng.randrange(256))
            ctx.set(dut.o.ready, 0)
            before = ctx.get(dut.i.ready)
            ctx.set(dut.o.ready, 1)
            seen.append(before == ctx.get(dut.i.ready))
            ctx.set(dut.o.ready, rng.random() < 0.5)
            await ctx.tick()

    sim.add_testbench(bench)
    sim.run()
    assert all(seen)

