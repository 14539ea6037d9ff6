"""hdl.pipeline: field_registers (one register per field, the port's payload
their concatenation, fields written under different conditions) and
Stage.delay's memory rings."""

import gc
import random
import re
import warnings

import pytest
from amaranth.hdl import Fragment, Module, Signal, UnusedElaboratable, signed, unsigned
from amaranth.lib import stream
from amaranth.lib.data import ArrayLayout, StructLayout, UnionLayout
from amaranth.sim import Simulator

from hshade.hdl.pipeline import (MEMORY_DELAY_MIN, MEMORY_DELAY_WIDTH, Stage, layout_leaves,
                                  field_registers)
from hshade.sim.engines.harness import pack, unpack

LAYOUT = StructLayout({
    "a": unsigned(3),
    "pair": ArrayLayout(StructLayout({"lo": unsigned(5), "hi": unsigned(2)}), 2),
    "u": UnionLayout({"x": unsigned(4), "y": unsigned(6)}),    # one leaf: members overlap
    "b": unsigned(1),
})


def test_leaves_cover_the_layout_in_order():
    leaves = list(layout_leaves(LAYOUT))
    assert [(o, s.width) for o, s, _ in leaves] == [(0, 3), (3, 5), (8, 2), (10, 5), (15, 2),
                                                    (17, 6), (23, 1)]
    assert [p for _, _, p in leaves][1] == ("pair", 0, "lo")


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


# -- steps: values that know where they are made ---------------------------------

def _staged(width=MEMORY_DELAY_WIDTH):
    """A stage and an input ``x`` placed at step 0."""
    m = Module()
    advance = Signal(name="advance")
    stage = Stage(m, advance)
    x = stage.mark(Signal(width, name="x"), 0)
    return m, advance, stage, x


def _registers(m, ports, prefix):
    """The names of the registers of ``m`` named ``{prefix}...``, from its
    Verilog (one ``reg`` each, as Yosys writes a flip-flop)."""
    from amaranth.back import verilog
    text = verilog.convert(m, ports=ports, emit_src=False)
    return re.findall(rf"^\s*reg (?:\[\d+:0\] )?({prefix}\w*) = ", text, re.M)


def _delay_rows(stage):
    return [(d["value"], d["from"], d["to"], d["ring"]) for d in stage.schedule()["delays"]]


@pytest.mark.parametrize("k", [1, 3, MEMORY_DELAY_MIN - 1])
def test_a_value_read_k_steps_later_gets_k_registers(k):
    m, advance, stage, x = _staged()
    out = stage.at(x, k)
    assert stage.step_of(out) == k
    assert _delay_rows(stage) == [("x", 0, k, False)]
    assert not m._named_submodules
    names = _registers(m, [advance, x, out], "x_d")
    assert sorted(names) == sorted(f"x_d{i}" for i in range(1, k + 1))


@pytest.mark.parametrize("k,width,ring", [
    (MEMORY_DELAY_MIN + 1, 16, True),                      # 9 steps, 16 bits: a ring
    (MEMORY_DELAY_MIN, MEMORY_DELAY_WIDTH, True),
    (MEMORY_DELAY_MIN - 1, 16, False),                     # too short
    (MEMORY_DELAY_MIN + 1, MEMORY_DELAY_WIDTH - 1, False),  # too narrow
])
def test_a_long_wide_read_is_a_ring_as_stage_delay_makes_it(k, width, ring):
    m, advance, stage, x = _staged(width)
    stage.at(x, k)
    assert _delay_rows(stage) == [("x", 0, k, ring)]
    assert ("x_ring" in m._named_submodules) == ring
    Fragment.get(m, None)


def test_control_reads_reset_and_are_never_rings():
    m, advance, stage, x = _staged(16)
    valid = stage.at(x, MEMORY_DELAY_MIN + 4, control=True)
    assert not valid.reset_less and not m._named_submodules
    assert stage.at(x, 2) is not stage.at(x, 2, control=True)   # data and control: two lines
    Fragment.get(m, None)


def test_two_reads_share_one_delay_line():
    m, advance, stage, x = _staged(4)
    three = stage.at(x, 3)
    assert stage.at(x, 3) is three
    two = stage.at(x, 2)                      # a tap of the same line: no register more
    five = stage.at(x, 5)                     # the line extended from its last tap
    assert _delay_rows(stage) == [("x", 0, 3, False), ("x", 3, 5, False)]
    assert [two.name, three.name, five.name] == ["x_d2", "x_d3", "x_d5"]
    Fragment.get(m, None)


def test_a_read_inside_a_ring_builds_its_own_chain():
    m, advance, stage, x = _staged(16)
    stage.at(x, 12)
    stage.at(x, 4)
    assert _delay_rows(stage) == [("x", 0, 12, True), ("x", 0, 4, False)]
    Fragment.get(m, None)


def test_reading_before_the_step_a_value_is_made_is_refused():
    m, advance, stage, x = _staged()
    with stage.step("one"):
        y = stage.reg(x + 1, name="y")
    with pytest.raises(ValueError, match=r"one_y: read at step 0, before step 1, where it is "
                                         r"made"):
        stage.at(y, 0)
    Fragment.get(m, None)


def test_an_expression_of_two_steps_is_refused_with_its_signals():
    m, advance, stage, x = _staged()
    y = stage.reg(x, name="y")
    with pytest.raises(ValueError, match=r"reads values of different steps \(step 0: x; "
                                         r"step 1: y\)"):
        stage.reg(x + y, name="sum")
    stage.reg(stage.at(x, 1) + y, name="sum")
    Fragment.get(m, None)


def test_a_step_reads_the_step_before_it():
    m, advance, stage, x = _staged()
    with stage.step("one"):
        y = stage.reg(x, name="y")
    with stage.step("two"):
        z = stage.reg(y, name="z")
    with stage.step("three"):
        with pytest.raises(ValueError, match=r"three_late: reads a value of step 1 in step 3 "
                                             r"\(three\), which reads step 2: read it as "
                                             r"stage.at\(value\)"):
            stage.reg(y, name="late")
        w = stage.reg(stage[y] + z, name="w")
    assert (stage.step_of(w), w.name, stage.now) == (3, "three_w", 3)
    Fragment.get(m, None)


def test_a_helper_may_register_a_step_later_what_its_step_made():
    m, advance, stage, x = _staged()
    with stage.step("operands"):
        a = stage.reg(x, name="a")
        p = stage.reg(a * a, name="prod")     # the product, a step after its operand
    with stage.step("sum"):                   # after the last value made: step 3
        s = stage.reg(p + 1, name="s")
    assert [stage.step_of(v) for v in (a, p, s)] == [1, 2, 3]
    rows = [(r["step"], r["name"], r["values"]) for r in stage.schedule()["steps"]]
    assert rows == [(1, "operands", ["operands_a"]), (2, "operands", ["operands_prod"]),
                    (3, "sum", ["sum_s"])]
    Fragment.get(m, None)


def test_scopes_count_from_their_input_and_name_their_registers():
    m, advance, stage, x = _staged()
    with stage.step("abs"):
        a = stage.reg(x, name="a")
    with stage.scope("inner", start=x):       # beside "abs", from step 0
        with stage.step("first"):
            b = stage.reg(x, name="b")
        with stage.step("second"):
            c = stage.reg(b, name="c")
    assert (stage.now, c.name, stage.step_of(a), stage.step_of(c)) == (2, "inner_second_c", 1, 2)
    with stage.step("after"):                 # the steps go on from the inner ones
        d = stage.reg(c + stage[a], name="d")
    assert stage.step_of(d) == 3
    Fragment.get(m, None)


def test_a_register_of_a_layout_knows_its_step():
    """``stage.reg(..., shape=layout)`` is a View; its fields are at the
    register's step, and reading one later is delayed like any value."""
    m, advance, stage, x = _staged(8)
    pair = StructLayout({"lo": 4, "hi": 4})
    with stage.step("split"):
        p = stage.reg(x, name="p", shape=pair)
    assert stage.step_of(p.hi) == 1
    assert stage.step_of(stage.at(p.lo, 3)) == 3
    Fragment.get(m, None)


def test_held_values_have_no_step_and_are_not_delayed():
    m, advance, stage, x = _staged()
    config = Signal(8, name="config")
    held = stage.reg(config, name="held")
    assert stage.step_of(held) is None and stage.at(held, 5) is held
    assert stage.step_of(x + held) == 0
    assert stage.schedule()["held"] == ["held"]
    placed, = stage.placed(config)           # a datapath's input from a caller that counts by hand
    assert stage.step_of(placed) == stage.now
    Fragment.get(m, None)


def test_auto_delays_match_a_register_chain_under_stalls():
    """A value read 3 and 10 steps later (a chain, then a ring) against
    registers built one by one, with random stalls."""
    m, advance, stage, x = _staged(12)
    near, far = stage.at(x, 3), stage.at(x, 13)
    chain = [x]
    for i in range(13):
        chain.append(stage.delay(chain[-1], 1, name=f"ref{i}"))
    sim = Simulator(m)
    sim.add_clock(1e-6)
    rng = random.Random(7)

    async def bench(ctx):
        for cycle in range(200):
            ctx.set(advance, rng.random() < 0.7)
            ctx.set(x, rng.randrange(1 << 12))
            await ctx.tick()
            assert (ctx.get(near), ctx.get(far)) == (ctx.get(chain[3]), ctx.get(chain[13])), cycle
    sim.add_testbench(bench)
    sim.run()


def test_a_declared_latency_must_be_the_built_one():
    from hshade.hdl.log2 import Log2Unit

    class Wrong(Log2Unit):
        latency = 4
    with warnings.catch_warnings():
        # the build stops half-way: its module and tables, never used, collected here
        warnings.simplefilter("ignore", UnusedElaboratable)
        with pytest.raises(ValueError, match="Wrong: latency 4 declared, 5 built"):
            Fragment.get(Wrong(), None)
        gc.collect()


def test_the_module_docstring_example():
    m, advance, stage, x = _staged()
    y = stage.mark(Signal(8, name="y"), 2)

    def twice_plus(stage, x, y):
        with stage.scope("tp", start=x):
            with stage.step("double"):
                d = stage.reg(x << 1, name="d")
            with stage.step("add", at=3):
                s = stage.reg(stage[d] + y, name="s")
        return s
    s = twice_plus(stage, x, y)
    assert (s.name, stage.step_of(s)) == ("tp_add_s", 3)
    assert _delay_rows(stage) == [("tp_double_d", 1, 2, False)]
    assert stage.delay(x, 0, name="none") is x
    Fragment.get(m, None)
