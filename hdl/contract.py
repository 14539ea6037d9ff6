"""The stream contract of a block, as formal properties.

:class:`StreamContract` wraps a block with a stream input ``i`` and output
``o`` (other inputs left free) and asserts, on every cycle after reset:

1. *hold*: once ``o.valid`` is offered and not taken, the next cycle still
   offers it, with the same payload;
2. *no output without input*: the items out never exceed the items in, and
   ``o.valid`` is never high with nothing inside;
3. *conservation*: for a block that emits one item per item taken
   (``ratio=1``), once the input has been idle and the output ready for
   ``drain`` cycles, every item taken has come out (none lost inside).

``hshade.sim.flow.formal`` (``make formal``) proves these with yosys-smtbmc by
bounded model checking from reset.
"""

from amaranth.hdl import Assert, Assume, Elaboratable, Module, ResetSignal, Signal, Value
from amaranth.lib.wiring import In


__all__ = ["StreamContract"]


class StreamContract(Elaboratable):
    """Properties of ``block``'s stream handshake.

    Parameters
    ----------
    block : Component with ``i`` and ``o`` streams
    drain : int
        Cycles with no input and the output ready after which all items
        taken must have come out; None for blocks that emit a varying number
        of items per input (a rasterizer), which skips conservation and
        weakens property 2 to: no output before the first input.
    count_width : int
        Width of the item counters (the bound of the proof limits the
        counts anyway).
    i, o : str
        The names of the input and output streams.
    """
    def __init__(self, block, *, drain, count_width=8, i="i", o="o"):
        self.block = block
        self.drain = drain
        self.count_width = count_width
        self.i_name, self.o_name = i, o

    def free_inputs(self):
        """The block's inputs, left free for the solver: the ports of the
        wrapper."""
        return [Value.cast(value) for _, member, value in self.block.signature.flatten(self.block)
                if member.flow == In]

    def elaborate(self, platform):
        m = Module()
        m.submodules.block = block = self.block
        i, o = getattr(block, self.i_name), getattr(block, self.o_name)

        # reset in the first cycle, then never again
        first = Signal(init=1, reset_less=True)   # reset must not re-arm it
        m.d.sync += first.eq(0)
        m.d.comb += Assume(ResetSignal() == first)

        n_in = Signal(self.count_width)
        n_out = Signal(self.count_width)
        with m.If(i.valid & i.ready):
            m.d.sync += n_in.eq(n_in + 1)
        with m.If(o.valid & o.ready):
            m.d.sync += n_out.eq(n_out + 1)

        # 1: hold
        held = Signal()
        held_payload = Signal.like(Value.cast(o.payload), name="held_payload")
        m.d.sync += [held.eq(o.valid & ~o.ready & ~first),
                     held_payload.eq(Value.cast(o.payload))]
        with m.If(held & ~first):
            m.d.comb += [Assert(o.valid, "hold: o.valid dropped before o.ready"),
                         Assert(Value.cast(o.payload) == held_payload,
                                "hold: o.payload changed before o.ready")]

        # 2: no output without input
        with m.If(~first):
            if self.drain is None:
                with m.If(n_in == 0):
                    m.d.comb += Assert(~o.valid, "o.valid before any input")
            else:
                m.d.comb += Assert(n_out <= n_in, "more items out than in")
                with m.If(n_in == n_out):
                    m.d.comb += Assert(~o.valid, "o.valid with nothing inside")

        # 3: conservation
        if self.drain is not None:
            quiet = Signal(range(self.drain + 2))
            with m.If(~i.valid & o.ready & ~first):
                with m.If(quiet <= self.drain):
                    m.d.sync += quiet.eq(quiet + 1)
            with m.Else():
                m.d.sync += quiet.eq(0)
            with m.If((quiet > self.drain) & ~first):
                m.d.comb += Assert(n_in == n_out, "an item was lost inside")
        return m
