"""The stream contract's proofs can fail: a handshake that ignores
back-pressure is caught, an enable register that does not hold its free
is caught, and a real block passes (``make formal`` proves them all)."""

from amaranth.hdl import Module, Signal
from amaranth.lib import wiring, stream
from amaranth.lib.wiring import In, Out

from hshade.hdl.exp2 import Exp2Unit
from hshade.hdl.pipeline import can_take, load_ahead
from hshade.sim.flow.formal import prove, failures


class IgnoresReady(wiring.Component):
    """A register stage that takes input whether or not its output was taken."""
    i: In(stream.Signature(8))
    o: Out(stream.Signature(8))

    def elaborate(self, platform):
        m = Module()
        m.d.comb += self.i.ready.eq(1)
        m.d.sync += [self.o.valid.eq(self.i.valid), self.o.payload.eq(self.i.payload)]
        return m


class LateEnable(wiring.Component):
    """A register stage whose load enable is loaded ahead with the wrong
    next value (its free of the present state, one cycle late)."""
    i: In(stream.Signature(8))
    o: Out(stream.Signature(8))

    def elaborate(self, platform):
        m = Module()
        free = can_take(self.o)
        en = load_ahead(m, Signal(init=1, name="en_late"), free, free, platform=platform)
        m.d.comb += self.i.ready.eq(free)
        with m.If(en):
            m.d.sync += [self.o.valid.eq(self.i.valid), self.o.payload.eq(self.i.payload)]
        return m


class DropsItems(wiring.Component):
    """A register stage that gives up on an item its consumer stalls."""
    i: In(stream.Signature(8))
    o: Out(stream.Signature(8))

    def elaborate(self, platform):
        m = Module()
        m.d.comb += self.i.ready.eq(~self.o.valid | self.o.ready)
        with m.If(self.i.ready):
            m.d.sync += [self.o.valid.eq(self.i.valid), self.o.payload.eq(self.i.payload)]
        with m.Else():
            m.d.sync += self.o.valid.eq(0)
        return m


def test_broken_handshake_is_caught():
    ok, log = prove(IgnoresReady(), drain=2, depth=8, name="ignores_ready")
    assert not ok and "Assert failed" in failures(log)


def test_broken_valid_is_caught():
    ok, log = prove(DropsItems(), drain=3, depth=8, name="drops_items")
    assert not ok


def test_wrong_enable_register_is_caught():
    """The flow proves the design's own invariants too: an enable register
    that does not hold its free fails the block's assertion (the
    contract's are the wrapper's, ``top``'s)."""
    ok, log = prove(LateEnable(), drain=2, depth=8, name="late_enable")
    assert not ok and "Assert failed in top.block:" in failures(log)


def test_real_block_passes():
    unit = Exp2Unit()
    ok, log = prove(unit, drain=unit.latency, depth=20, name="exp2")
    assert ok, failures(log)


def test_top_bound_reaches_the_fragments():
    """The top's proof is bounded past its first fragment: on the module the
    proof checks (``formal._top``), a Phong triangle right after a CONFIG
    command has its first fragment out before ``TOP_DEPTH`` cycles, so the
    fragment stream's rules are checked on real fragments too."""
    from hshade.hdl.layouts import Mode
    from hshade.model.light import LightSetup
    from hshade.model.scene import builtin_scene
    from hshade.model.shader import OP_CONFIG, triangle_command
    from hshade.sim.flow.formal import TOP_DEPTH, _top
    from hshade.sim.render import threshold_of
    from hshade.sim.engines.shader_sim import run_shader
    lighting = builtin_scene("square10").lighting
    setup = LightSetup.from_lighting(lighting, threshold=threshold_of(lighting))
    up = [0, 0, 1 << 14]
    commands = [{"op": OP_CONFIG, "body": {"config": setup.port_value()}},
                triangle_command([(0, 0), (4, 0), (0, 4)], [100] * 3, [up] * 3, up,
                                 Mode.PHONG.value)]
    run = run_shader(_top(), commands)
    assert run.frag_cycles
    # reset and the cycle a fragment is offered in, with a margin
    assert run.frag_cycles[0] + 5 < TOP_DEPTH, run.frag_cycles[0]
