"""The design's own invariants: the platform that asserts them
(:class:`CheckInvariants`), and the enables loaded a cycle ahead that they
are about (:func:`load_ahead`)."""

from amaranth.hdl import Assert


__all__ = ["CheckInvariants", "checks_invariants", "load_ahead"]


class CheckInvariants:
    """The platform of an elaboration that checks the design's own
    invariants (:func:`load_ahead`'s): each becomes an ``Assert``, which
    the formal flow proves from reset (``sim/flow/formal.py``) and the Amaranth
    simulator checks on every cycle of a run (``sim/engines/harness.py``,
    ``sim/engines/shader_sim.py``). Verilog and synthesis elaborations pass no such
    platform, so the generated Verilog holds no assertion."""


def checks_invariants(platform):
    return isinstance(platform, CheckInvariants)


def load_ahead(m, reg, ahead, now, *, platform=None):
    """Load ``reg`` on every cycle with ``ahead``, a function's value on the
    next state, so that it holds that function of the current state,
    ``now`` (its ``init`` being the value on the reset state). A wide
    enable so built starts at a flip-flop, and the control logic, which
    computes ``now`` on nets of a few loads, stays off its fan-out
    (docs/raster.md, "Enables"). On a :class:`CheckInvariants` platform,
    ``reg == now`` is asserted on every cycle."""
    m.d.sync += reg.eq(ahead)
    if checks_invariants(platform):
        # checked at each clock edge, on the settled values (a comb assertion
        # would see the simulator's delta cycles between the two)
        m.d.sync += Assert(reg == now, f"{reg.name} differs from the free it is loaded ahead with")
    return reg
