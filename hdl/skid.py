"""A register slice between two stream blocks.

Every block here is a global-stall pipeline whose ``i.ready`` follows its
``o.ready`` combinationally, so chained blocks form one ready path from the
module's output back to its first register, and that path, with the fan-out
of each block's enable, sets the clock. A :class:`SkidBuffer` cuts it:
``i.ready`` is a register (it does not depend on ``o.ready``), and so are
``o.valid`` and ``o.payload``.
"""

from amaranth.hdl import Module, Mux, Signal
from amaranth.lib import wiring, stream
from amaranth.lib.wiring import In, Out

from .pipeline import can_take, payload_register


__all__ = ["SkidBuffer"]


class SkidBuffer(wiring.Component):
    """An output register and a skid register: one cycle of latency, one
    item per cycle, nothing lost or reordered under back-pressure.

    When the output is stalled, an item already accepted (``i.ready`` was
    high) waits in the skid register, and ``i.ready`` drops until it has
    moved to the output.

    Parameters
    ----------
    shape : the payload's shape (keyword-only)

    Members
    -------
    i : In(stream.Signature(shape))
    o : Out(stream.Signature(shape))
    busy : Out(1)
        An item is inside.
    """
    def __init__(self, *, shape):
        self.shape = shape
        super().__init__({
            "i": In(stream.Signature(shape)),
            "o": Out(stream.Signature(shape)),
            "busy": Out(1),
        })

    #: Cycles from an item taken to it offered, with no stall.
    latency = 1

    def elaborate(self, platform):
        m = Module()
        held = Signal(name="skid_valid")
        # the payload registers are data: no reset (see hdl.pipeline.Stage)
        skid = Signal(self.shape, name="skid", reset_less=True)
        out = payload_register(m, self.o.payload, name="out")
        m.d.comb += [self.i.ready.eq(~held), self.busy.eq(self.o.valid | held)]
        with m.If(can_take(self.o)):
            # the output loads: the waiting item first, else the input's
            m.d.sync += [self.o.valid.eq(held | self.i.valid),
                         out.eq(Mux(held, skid, self.i.payload)),
                         held.eq(0)]
        with m.Elif(self.i.valid & ~held):
            m.d.sync += [held.eq(1), skid.eq(self.i.payload)]
        return m
