"""hdl.pipeline: field_registers (one register per field, the port's payload
their concatenation, fields written under different conditions) and
Stage.delay's memory rings."""

import random

import pytest
from amaranth.hdl import Fragment, Module, Signal, signed, unsigned
from amaranth.lib import stream
from amaranth.lib.data import ArrayLayout, StructLayout, UnionLayout
from amaranth.sim import Simulator

from hshade.hdl.pipeline import MEMORY_DELAY_MIN, MEMORY_DELAY_WIDTH, Stage, _leaves, field_registers
from hshade.sim.harness import pack, unpack

LAYOUT = StructLayout({
    "a": unsigned(3),
    "pair": ArrayLayout(StructLayout({"lo": unsigned(5), "hi": unsigned(2)}), 2),
    "u": UnionLayout({"x": unsigned(4), "y": unsigned(6)}),    # one leaf: members overlap
    "b": unsigned(1),
})


def test_leaves_cover_the_layout_in_order():
    leaves = sorted(_leaves(LAYOUT))
    assert [(o, w) for o, w, _ in leaves] == [(0, 3), (3, 5), (8, 2), (10, 5), (15, 2),
                                              (17, 6), (23, 1)]
    assert [p for _, _, p in leaves][1] == ("pair", "0", "lo")


def test_fields_written_apart_read_as_one_payload():
    m = Module()
    port = stream.Signature(LAYOUT).create()
    sel = Signal(2)
    rec = field_registers(m, port.payload, name="rec")
    with m.If(sel == 1):
        m.d.sync += [rec.a.eq(5), rec.pair[1].lo.eq(17)]
    with m.If(sel == 2):
        m.d.sync += [rec.pair[0].hi.eq(3), rec.u.y.eq(41), rec.b.eq(1)]
    sim = Simulator(m)
    sim.add_clock(1e-6)
    seen = []

    async def bench(ctx):
        for s in (1, 0, 2):
            ctx.set(sel, s)
            await ctx.tick()
            seen.append(ctx.get(port.payload.as_value()))
    sim.add_testbench(bench)
    sim.run()
    expected = {"a": 5, "pair": [{"lo": 0, "hi": 3}, {"lo": 17, "hi": 0}], "u": {"y": 41}, "b": 1}
    first = {"a": 5, "pair": [{"lo": 0, "hi": 0}, {"lo": 17, "hi": 0}], "u": {}, "b": 0}
    assert seen[0] == seen[1] == pack(LAYOUT, first)
    assert seen[2] == pack(LAYOUT, expected)
    assert unpack(LAYOUT, seen[2])["u"]["y"] == 41


@pytest.mark.parametrize("cycles", [MEMORY_DELAY_MIN, 9, 15, 16, 17, 18, 20, 34])
def test_memory_delay_matches_a_register_chain_under_stalls(cycles):
    """A data delay long enough to be a memory ring gives, at every cycle,
    what a chain of ``cycles`` registers on the same enable gives, with
    random stalls (seeded), a signed value, rings of a power-of-two length
    and not."""
    m = Module()
    advance, value = Signal(), Signal(signed(MEMORY_DELAY_WIDTH + 1))
    stage = Stage(m, advance)
    ring = stage.delay(value, cycles, name="ring")
    chain = value
    for i in range(cycles):                # the reference: registers only
        chain = stage.reg(chain, name=f"chain{i}")
    assert ring.shape() == chain.shape() == value.shape()
    assert "ring_ring" in m._named_submodules
    sim = Simulator(m)
    sim.add_clock(1e-6)
    rng = random.Random(cycles)

    async def bench(ctx):
        for cycle in range(12 * cycles):
            ctx.set(advance, rng.random() < 0.7)
            ctx.set(value, rng.randrange(-1 << MEMORY_DELAY_WIDTH, 1 << MEMORY_DELAY_WIDTH))
            await ctx.tick()
            assert ctx.get(ring) == ctx.get(chain), f"cycle {cycle}"
    sim.add_testbench(bench)
    sim.run()


def test_short_and_control_delays_stay_registers():
    m = Module()
    stage = Stage(m, Signal())
    stage.delay(Signal(MEMORY_DELAY_WIDTH), MEMORY_DELAY_MIN - 1, name="short")
    stage.delay(Signal(MEMORY_DELAY_WIDTH - 1), MEMORY_DELAY_MIN, name="narrow")
    stage.delay(Signal(MEMORY_DELAY_WIDTH), MEMORY_DELAY_MIN + 4, name="valid", control=True)
    assert not m._named_submodules
    Fragment.get(m, None)


def test_a_delay_longer_than_the_step_counter_is_refused():
    m = Module()
    with pytest.raises(ValueError, match="a delay of 300 steps exceeds"):
        Stage(m, Signal()).delay(Signal(MEMORY_DELAY_WIDTH), 300, name="long")
    Fragment.get(m, None)
