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

from .dsp import product_register


__all__ = ["MEMORY_DELAY_MIN", "MEMORY_DELAY_WIDTH", "MEMORY_DELAY_BITS", "Stage",
           "StreamPipeline", "field_registers", "load_ahead", "payload_register"]

#: Data delays of this many steps or more are memories (:meth:`Stage.delay`).
MEMORY_DELAY_MIN = 8
#: ... and at least this many bits wide (a narrower one is a few registers).
MEMORY_DELAY_WIDTH = 8
#: Width of a stage's step counter: delays up to 2^MEMORY_DELAY_BITS steps.
MEMORY_DELAY_BITS = 8


def payload_register(m, payload, *, name):
    """A register without reset that drives a port's ``payload``: the
    port's own signal would reset, and a payload is data (see
    :class:`Stage`). Assign the returned register, not the port."""
    reg = Signal(payload.shape(), name=name, reset_less=True)
    m.d.comb += payload.eq(reg)
    return reg


def load_ahead(m, reg, ahead, now, *, probes=None):
    """Load ``reg`` on every cycle with ``ahead``, a function's value on the
    next state, so that it holds that function of the current state,
    ``now`` (its ``init`` being the value on the reset state). A wide
    enable so built starts at a flip-flop, and the control logic, which
    computes ``now`` on nets of a few loads, stays off its fan-out
    (docs/raster.md, "Enables"). With a dict ``probes``,
    ``probes[reg.name]`` is ``(reg, now)``, for a test to check them equal
    on every cycle."""
    m.d.sync += reg.eq(ahead)
    if probes is not None:
        probes[reg.name] = (reg, now)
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
    platform : the elaboration's platform; on a
        :class:`~hshade.hdl.dsp.DspTarget`, :meth:`product` is a DSP block.
    """
    def __init__(self, m, advance, *, platform=None):
        self.m = m
        self.advance = advance
        self.platform = platform
        self._step = None

    def _step_counter(self):
        """Counts the stage's steps (modulo 2^MEMORY_DELAY_BITS), for the
        memory delays' rings; built once, on first use. Its value never
        matters, only that every ring's ports move with it, so it does not
        reset."""
        if self._step is None:
            self._step = Signal(MEMORY_DELAY_BITS, name="delay_step", reset_less=True)
            with self.m.If(self.advance):
                self.m.d.sync += self._step.eq(self._step + 1)
        return self._step

    def reg(self, value, *, name, shape=None, control=False):
        """A register loaded with ``value`` when the pipeline advances."""
        value = Value.cast(value)
        sig = Signal(shape if shape is not None else value.shape(), name=name,
                     reset_less=not control)
        with self.m.If(self.advance):
            self.m.d.sync += sig.eq(value)
        return sig

    def product(self, a, b, *, name):
        """``a * b`` in a register, one step later: in the generic RTL a
        ``*`` and a register; on a :class:`~hshade.hdl.dsp.DspTarget`, where
        the operands fit, a MULT18X18D whose output register is that
        register (see :func:`~hshade.hdl.dsp.product_register`)."""
        return product_register(self, a, b, name=name, platform=self.platform)

    def delay(self, value, cycles, *, name, control=False):
        """``value`` delayed by ``cycles`` pipeline steps.

        A data delay of :data:`MEMORY_DELAY_MIN` steps or more and
        :data:`MEMORY_DELAY_WIDTH` bits or more is a memory (see
        :meth:`_memory_delay`); a shorter or narrower one, or a control one
        (whose registers reset), is a chain of registers.
        """
        value = Value.cast(value)
        if not control and cycles >= MEMORY_DELAY_MIN and len(value) >= MEMORY_DELAY_WIDTH:
            return self._memory_delay(value, cycles, name=name)
        for i in range(cycles):
            value = self.reg(value, name=f"{name}_d{i + 1}", control=control)
        return value

    def _memory_delay(self, value, cycles, *, name):
        """``cycles - 1`` steps in a memory, then one register.

        The memory is a ring written at the stage's step counter and read,
        through a synchronous port, ``cycles - 2`` entries behind it: that
        port's register is step ``cycles - 1``. Both ports move on
        ``advance``, so a stall holds the ring and the read data. The last
        register lets the memory sit anywhere on the chip (a block RAM's
        read data is slow) and holds the value beside its consumers. The
        ring asks for a block RAM (``ram_style``): on an ECP5 a 20-step
        delay of 69 bits is then two block RAMs and 69 flip-flops instead
        of 1,380 flip-flops (as LUT RAM, the whole module's rings took
        some 550 LUT4 more, docs/arithmetic.md).
        """
        behind = cycles - 2
        depth = 1 << behind.bit_length()        # more entries than `behind`
        if depth > 1 << MEMORY_DELAY_BITS:
            raise ValueError(f"{name}: a delay of {cycles} steps exceeds the step counter's "
                             f"{1 << MEMORY_DELAY_BITS}")
        mem = Memory(shape=value.shape(), depth=depth, init=[], attrs={"ram_style": "block"})
        self.m.submodules[f"{name}_ring"] = mem
        step = self._step_counter()
        write = mem.write_port()
        read = mem.read_port(domain="sync")
        width = (depth - 1).bit_length()
        self.m.d.comb += [write.addr.eq(step[:width]), write.data.eq(value),
                          write.en.eq(self.advance),
                          read.addr.eq((step - behind)[:width]), read.en.eq(self.advance)]
        return self.reg(read.data, name=f"{name}_d{cycles}")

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
        stage = Stage(m, advance, platform=platform)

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
