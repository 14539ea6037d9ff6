"""The stream contract's proofs can fail: a handshake that ignores
back-pressure is caught, and a real block passes (``make formal`` proves
them all)."""

from amaranth.hdl import Module
from amaranth.lib import wiring, stream
from amaranth.lib.wiring import In, Out

from hshade.hdl.exp2 import Exp2Unit
from hshade.sim.formal import prove, failures


class IgnoresReady(wiring.Component):
    """A register stage that takes input whether or not its output was taken."""
    i: In(stream.Signature(8))
    o: Out(stream.Signature(8))

    def elaborate(self, platform):
        m = Module()
        m.d.comb += self.i.ready.eq(1)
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


def test_real_block_passes():
    unit = Exp2Unit()
    ok, log = prove(unit, drain=unit.latency, depth=20, name="exp2")
    assert ok, failures(log)
