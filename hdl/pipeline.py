"""Pipeline plumbing shared by every datapath block.

The arithmetic units are *global-stall* pipelines: every register of a unit
moves on one enable, ``advance``. A stream-facing unit advances when its last
stage is empty or its output is taken::

    advance = ~o.valid | o.ready        i.ready = advance

so one item enters and one leaves per cycle while the consumer is ready, and
nothing moves (nothing is lost, nothing duplicated, the output payload holds)
while it is not. Datapaths are written as functions of a :class:`Stage`
builder, so a larger unit (the divider, the power unit, the light unit) can
embed a smaller one's datapath under its own ``advance``.
"""

from amaranth.hdl import Cat, Module, Shape, Signal, Value
from amaranth.lib import data, wiring, stream
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out


__all__ = ["Stage", "StreamPipeline", "field_registers", "payload_register"]


def payload_register(m, payload, *, name):
    """A register without reset that drives a port's ``payload``: the
    port's own signal would reset, and a payload is data (see
    :class:`Stage`). Assign the returned register, not the port."""
    reg = Signal(payload.shape(), name=name, reset_less=True)
    m.d.comb += payload.eq(reg)
    return reg


def _leaves(layout, offset=0, path=()):
    """``(offset, width, path)`` of each field of ``layout`` that is not a
    struct or an array (a union is one leaf: its members overlap)."""
    if isinstance(layout, (data.StructLayout, data.ArrayLayout)):
        for key, field in layout:
            yield from _leaves(field.shape, offset + field.offset, path + (str(key),))
    else:
        yield offset, Shape.cast(layout).width, path


def field_registers(m, payload, *, name):
    """Like :func:`payload_register`, but one register for each field: a
    record written field by field under different conditions then has a
    multiplexer per field, not one as wide as the record for each
    condition (which a simulator evaluates whole, word by word). Returns a
    :class:`~amaranth.lib.data.View` of the registers; assign its fields."""
    layout = payload.shape()
    parts, at = [], 0
    for offset, width, path in sorted(_leaves(layout)):
        if offset > at:                    # padding: bits no field owns
            parts.append(Signal(offset - at, name=f"{name}_pad{at}", reset_less=True))
        parts.append(Signal(width, name="_".join((name,) + path), reset_less=True))
        at = offset + width
    if layout.size > at:
        parts.append(Signal(layout.size - at, name=f"{name}_pad{at}", reset_less=True))
    view = data.View(layout, Cat(*parts))
    m.d.comb += payload.eq(view)
    return view


class Stage:
    """Builds registers that load on one enable.

    A register is *data* unless built with ``control=True``: data registers
    do not reset (their value means nothing until the valid bit beside them
    says so), and only the valid bits do, which keeps the reset's fan-out
    small and the simulated model lean. ``tests/test_shader.py::
    test_reset_mid_frame`` fails for a valid bit of the shading module left
    without reset (the walker's ``pix_valid``, for one: three of its four
    cases). It does not reach :class:`StreamPipeline`, whose valid chain
    only the stand-alone arithmetic units use.

    Parameters
    ----------
    m : Module
    advance : Value
        The pipeline's enable.
    """
    def __init__(self, m, advance):
        self.m = m
        self.advance = advance
        self._n_memories = 0

    def reg(self, value, *, name, shape=None, control=False):
        """A register loaded with ``value`` when the pipeline advances."""
        value = Value.cast(value)
        sig = Signal(shape if shape is not None else value.shape(), name=name,
                     reset_less=not control)
        with self.m.If(self.advance):
            self.m.d.sync += sig.eq(value)
        return sig

    def delay(self, value, cycles, *, name, control=False):
        """``value`` delayed by ``cycles`` pipeline steps."""
        for i in range(cycles):
            value = self.reg(value, name=f"{name}_d{i + 1}", control=control)
        return value

    def lookup(self, words, width, addr, *, name):
        """A synchronous table read: ``words[addr]``, one step later.

        The read port's enable is ``advance``, so the data holds while the
        pipeline stalls, like every other register of it.
        """
        mem = Memory(shape=width, depth=len(words), init=words)
        self.m.submodules[name] = mem
        port = mem.read_port(domain="sync")
        self.m.d.comb += [port.addr.eq(addr), port.en.eq(self.advance)]
        return port.data


class StreamPipeline(wiring.Component):
    """Base of a fully pipelined unit with one stream in and one stream out.

    A subclass passes its payload layouts and implements
    :meth:`datapath`, which returns the output payload ``latency`` steps
    after the input.

    Members
    -------
    i : In(stream.Signature(in_layout))
    o : Out(stream.Signature(out_layout))
    """
    def __init__(self, in_layout, out_layout):
        super().__init__({
            "i": In(stream.Signature(in_layout)),
            "o": Out(stream.Signature(out_layout)),
        })

    @property
    def latency(self):
        """Cycles from an accepted input to its output, with no stall."""
        raise NotImplementedError

    #: Cycles between accepted inputs at full rate.
    initiation_interval = 1

    def datapath(self, stage, payload):
        """Build the datapath; return the output payload (a Value, or a dict
        of field values)."""
        raise NotImplementedError

    def elaborate(self, platform):
        m = Module()
        advance = Signal()
        m.d.comb += advance.eq(~self.o.valid | self.o.ready)
        stage = Stage(m, advance)

        result = self.datapath(stage, self.i.payload)
        if isinstance(result, dict):
            m.d.comb += [self.o.payload[k].eq(v) for k, v in result.items()]
        else:
            m.d.comb += self.o.payload.eq(result)

        valid = self.i.valid
        for n in range(self.latency):
            valid = stage.reg(valid, name=f"valid_{n + 1}", control=True)
        m.d.comb += [self.o.valid.eq(valid), self.i.ready.eq(advance)]
        return m
