"""A 32-bit word interface for the shading module, and its AXI4-Stream top.

::

    s_axis_cmd ─► CommandDeframer ─► ShadingModule ─┬─ frag ─► WordSerializer ─► m_axis_frag
    (32-bit words)  (header, body)   (cmd: COMMAND)  └─ frame ► WordSerializer ─► m_axis_frame
                                                                 (tdata_width-bit words)

A command is a header word (:class:`CommandHeader`: the op, the body's
length in words and a magic number) and then its body, the command's
member of ``COMMAND_LAYOUT.body`` in little-endian 32-bit words: body word
0 holds the member's bits 0..31, word 1 bits 32..63, and so on, the bits
above the member's size zero. A CLEAR or a READ_OUT is the header alone.
Every length in words comes from the layouts (:data:`BODY_WORDS`), so the
word map changes with them; ``docs/axis.md`` has it, generated.

``tlast`` on the command port ends a packet of one or more whole commands:
a DMA engine may send a frame's commands as one packet (``tlast`` on its
last word), a CPU each command as its own. The deframer rejects nothing
silently; each error adds one to ``errors`` and sets ``error`` to its kind
(:class:`DeframeError`), and what it drops is stated here:

- a header whose magic or reserved bits are wrong (``MAGIC``), or whose
  length is not its op's body length (``LENGTH``): the header and every
  word after it up to and including the packet's ``tlast`` are dropped
  (the words after a bad header cannot be trusted to be a command);
- ``tlast`` on a word before the last word of a command (``SHORT``): the
  partial command is dropped, and the next word is a header.

On the output ports an item (a fragment, a frame pixel) is the item's
layout in ``tdata_width``-bit words, least significant word first, the bits
above its size zero. ``m_axis_frag_tlast`` is high on the last word of every
fragment (a fragment is a packet: the host finds the record boundaries
without counting); ``m_axis_frame_tlast`` is high only on the last word of
the last pixel of a read-out (the buffers' bottom-right pixel, whatever the
tile's origin: the module's ``frame_last``), so one READ_OUT is one packet,
on every tile of a frame.
"""

from functools import lru_cache
from types import SimpleNamespace

from amaranth.hdl import Const, Module, Mux, Shape, Signal, Value
from amaranth.lib import data, enum, stream, wiring
from amaranth.lib.data import StructLayout
from amaranth.lib.wiring import In, Out

from ..formats import ShaderConfig
from .pipeline import can_take, payload_register
from .shader import FRAME_OUT_LAYOUT, STATUS_LAYOUT, Op, ShadingModule, command_layout


__all__ = ["WORD_BITS", "TDATA_WIDTHS", "HEADER_MAGIC", "CommandHeader", "DeframeError",
           "BODY_MEMBER", "body_layouts", "body_words", "BODY_LAYOUT", "BODY_WORDS",
           "word_layout", "item_layout",
           "words_of", "check_tdata_width", "axis_status_layout", "CommandDeframer",
           "WordSerializer", "AXIS_SIGNALS", "axis_members", "axis_port", "AxiStreamShader"]

#: Bits of a command word.
WORD_BITS = 32

#: The widths of ``tdata`` the output ports may have.
TDATA_WIDTHS = (32, 64, 128)

#: An AXI4-Stream port's signals, in their order on the module, and whether
#: each runs with the data (from the master) or against it (``tready``).
AXIS_SIGNALS = (("tdata", True), ("tvalid", True), ("tready", False), ("tlast", True))


def axis_members(prefix, *, master, tdata_width):
    """The flat members of an AXI4-Stream port named ``prefix`` (its signals
    ``{prefix}_tdata``, ... as AXI4-Stream names them): a master drives the
    data and reads ``tready``, a slave the other way."""
    forward, backward = (Out, In) if master else (In, Out)
    return {f"{prefix}_{name}": (forward if with_data else backward)(
                tdata_width if name == "tdata" else 1)
            for name, with_data in AXIS_SIGNALS}


def axis_port(component, prefix):
    """The signals of ``component``'s AXI4-Stream port ``prefix`` as one
    namespace (``.tdata``, ``.tvalid``, ``.tready``, ``.tlast``)."""
    return SimpleNamespace(**{name: getattr(component, f"{prefix}_{name}")
                              for name, _ in AXIS_SIGNALS})


#: The header's magic number, bits 16..31: ``"HS"`` in memory (0x48, 0x53).
HEADER_MAGIC = 0x5348


class CommandHeader(data.Struct):
    """The first word of every command.

    ``op`` (bits 0..1) is an :class:`~hshade.hdl.shader.Op`; ``reserved``
    (bits 2..7) must be zero (room for more ops); ``length`` (bits 8..15)
    is the body's length in words, which must be the op's
    (:data:`BODY_WORDS`); ``magic`` (bits 16..31) must be
    :data:`HEADER_MAGIC`, so that a stream that has lost its alignment
    (a body word taken for a header) is caught, not decoded."""
    op: Op
    reserved: 6
    length: 8
    magic: 16


assert data.Layout.cast(CommandHeader).size == WORD_BITS


class DeframeError(enum.Enum, shape=2):
    """The kind of the last command-port error (:class:`CommandDeframer`)."""
    NONE = 0      # none since reset
    MAGIC = 1     # a header's magic or reserved bits were wrong
    LENGTH = 2    # a header's length was not its op's body length
    SHORT = 3     # tlast came before the last word of a command


#: The ``COMMAND_LAYOUT.body`` member each op carries (None: no body).
BODY_MEMBER = {Op.CONFIG: "config", Op.TRIANGLE: "triangle", Op.CLEAR: "clear",
               Op.READ_OUT: "read_out"}

def words_of(bits, width=WORD_BITS):
    """Words of ``width`` bits that hold ``bits`` bits."""
    return -(-bits // width)


@lru_cache(maxsize=None)
def body_layouts(subpixel_bits=0):
    """The layout of the body of each op (None: no body), for a module
    with ``subpixel_bits``."""
    body = command_layout(subpixel_bits)["body"].shape
    return {op: (None if member is None else body[member].shape)
            for op, member in BODY_MEMBER.items()}


@lru_cache(maxsize=None)
def body_words(subpixel_bits=0):
    """The body's length in words of each op: its member's size, rounded
    up (a triangle's grows with the positions' subpixel bits)."""
    return {op: 0 if layout is None else words_of(layout.size)
            for op, layout in body_layouts(subpixel_bits).items()}


#: :func:`body_layouts` and :func:`body_words` of whole-pixel positions
#: (the default module's word map, docs/axis.md and the C header).
BODY_LAYOUT = body_layouts(0)
BODY_WORDS = body_words(0)


def word_layout(width):
    """A word of a stream port: ``data`` and AXI4-Stream's ``last``."""
    return StructLayout({"data": width, "last": 1})


def item_layout(shape):
    """An item going to a :class:`WordSerializer`: ``data`` and whether its
    last word ends a packet (``last``)."""
    return StructLayout({"data": shape, "last": 1})


def check_tdata_width(tdata_width):
    """Raise unless ``tdata_width`` is one of :data:`TDATA_WIDTHS`."""
    if isinstance(tdata_width, bool) or tdata_width not in TDATA_WIDTHS:
        raise ValueError(f"tdata_width must be one of {', '.join(map(str, TDATA_WIDTHS))}, "
                         f"not {tdata_width!r}")


def axis_status_layout():
    """The AXI4-Stream top's ``status`` sideband: the shading module's
    counters and busy flag (``shader``), the command port's error count
    (``cmd_errors``, 32 bits, wrapping) and last error (``cmd_error``),
    and ``busy``: a command, fragment or frame word is anywhere inside."""
    return StructLayout({"shader": STATUS_LAYOUT, "cmd_errors": 32, "cmd_error": DeframeError,
                         "busy": 1})


class _State(enum.Enum, shape=2):
    HEADER = 0    # the next word is a header
    BODY = 1      # the next word is the body word ``count`` of ``header``
    DISCARD = 2   # dropping words up to the packet's tlast (after a bad header)


class CommandDeframer(wiring.Component):
    """32-bit command words to :func:`~hshade.hdl.shader.command_layout`
    commands (``subpixel_bits``, keyword-only, of the vertex positions:
    0 by default).

    One word is taken per cycle; a command goes to ``o`` on the cycle after
    its last word. Only a command's last word (a bodiless command's header)
    waits for ``o``: the body words before it are taken while ``o`` still
    holds the command before. Errors as in the module's description.

    Members
    -------
    i : In(stream.Signature(word_layout(32)))
        The words, with ``last`` (AXI4-Stream ``tlast``).
    o : Out(stream.Signature(command_layout(subpixel_bits)))
    errors : Out(32)
        Errors since reset (wraps).
    error : Out(DeframeError)
        The kind of the last error.
    busy : Out(1)
        A command is partly taken or waits on ``o``, or a packet is being
        dropped.
    """
    def __init__(self, *, subpixel_bits=0):
        self.layout = command_layout(subpixel_bits)
        self.body_words = body_words(subpixel_bits)
        #: The most body words a command has.
        self.max_body_words = max(self.body_words.values())
        super().__init__({
            "i": In(stream.Signature(word_layout(WORD_BITS))),
            "o": Out(stream.Signature(self.layout)),
            "errors": Out(32),
            "error": Out(DeframeError),
            "busy": Out(1),
        })

    def elaborate(self, platform):
        m = Module()
        n = self.max_body_words
        body_bits = self.layout["body"].shape.size
        word, last = self.i.payload.data, self.i.payload.last
        incoming = CommandHeader(word)
        state = Signal(_State, name="state")
        # the header of the command whose body is coming, and the body
        # words so far (data: no reset; a header clears the body, so that
        # the bits a shorter member leaves are zero)
        header = Signal(CommandHeader, name="header", reset_less=True)
        body = Signal(n * WORD_BITS, name="body", reset_less=True)
        count = Signal(range(n), name="body_count")
        out = payload_register(m, self.o.payload, name="command")

        # (if/elif and multiplexers rather than switches, whose Verilog is a
        # case statement without a default that Verilator's CASEINCOMPLETE
        # flags, as in hdl/depth.py)
        expected = Signal(8, name="expected_length")
        for op, words in self.body_words.items():
            with m.If(incoming.op == op):
                m.d.comb += expected.eq(words)
        good = (incoming.magic == HEADER_MAGIC) & (incoming.reserved == 0)
        length_ok = incoming.length == expected
        final = count == header.length - 1
        # the body with the word taken now in place: what a final word emits
        complete = Signal(n * WORD_BITS, name="complete_body")
        for k in range(n):
            m.d.comb += complete.word_select(k, WORD_BITS).eq(
                Mux(count == k, word, body.word_select(k, WORD_BITS)))

        room = can_take(self.o)
        in_header, in_body = state == _State.HEADER, state == _State.BODY
        m.d.comb += self.i.ready.eq(Mux(in_header, room, Mux(in_body, room | ~final, 1)))
        take = self.i.valid & self.i.ready

        def fail(kind):
            m.d.sync += [self.errors.eq(self.errors + 1), self.error.eq(kind)]

        with m.If(self.o.ready):
            m.d.sync += self.o.valid.eq(0)
        with m.If(take):
            with m.If(in_header):
                with m.If(~good | ~length_ok):
                    fail(Mux(good, DeframeError.LENGTH, DeframeError.MAGIC))
                    m.d.sync += state.eq(Mux(last, _State.HEADER, _State.DISCARD))
                with m.Elif(incoming.length == 0):
                    m.d.sync += [self.o.valid.eq(1), out.op.eq(incoming.op),
                                 out.body.as_value().eq(0)]
                with m.Elif(last):
                    fail(DeframeError.SHORT)
                with m.Else():
                    m.d.sync += [header.eq(incoming), count.eq(0), body.eq(0),
                                 state.eq(_State.BODY)]
            with m.Elif(in_body):
                for k in range(n):
                    with m.If(count == k):
                        m.d.sync += body.word_select(k, WORD_BITS).eq(word)
                with m.If(final):
                    m.d.sync += [self.o.valid.eq(1), out.op.eq(header.op),
                                 out.body.as_value().eq(complete[:body_bits]),
                                 state.eq(_State.HEADER)]
                with m.Elif(last):
                    fail(DeframeError.SHORT)
                    m.d.sync += state.eq(_State.HEADER)
                with m.Else():
                    m.d.sync += count.eq(count + 1)
            with m.Else():
                with m.If(last):
                    m.d.sync += state.eq(_State.HEADER)
        m.d.comb += self.busy.eq((state != _State.HEADER) | self.o.valid)
        return m


class WordSerializer(wiring.Component):
    """A wide item as ``tdata_width``-bit words, least significant first.

    An item of ``B`` bits leaves as ``ceil(B / tdata_width)`` words on as
    many cycles, the bits above ``B`` zero; the next item is taken on the
    cycle its predecessor's last word leaves, so words leave on every
    cycle while items wait. ``o.last`` is high on the last word of an item
    whose ``last`` was set.

    Parameters (keyword-only)
    ----------
    shape : the item's shape
    tdata_width : 32, 64 or 128

    Members
    -------
    i : In(stream.Signature(item_layout(shape)))
    o : Out(stream.Signature(word_layout(tdata_width)))
    busy : Out(1)
        Words of an item are still to leave.
    """
    def __init__(self, *, shape, tdata_width=32):
        check_tdata_width(tdata_width)
        self.shape, self.tdata_width = shape, tdata_width
        super().__init__({
            "i": In(stream.Signature(item_layout(shape))),
            "o": Out(stream.Signature(word_layout(tdata_width))),
            "busy": Out(1),
        })

    @property
    def words(self):
        """Words per item."""
        shape = self.shape
        bits = shape.size if isinstance(shape, data.Layout) else Shape.cast(shape).width
        return words_of(bits, self.tdata_width)

    def elaborate(self, platform):
        m = Module()
        n, width = self.words, self.tdata_width
        # the item's words still to leave, the next in the low bits: the
        # output is a register's slice, no multiplexer (data: no reset)
        item = Signal(n * width, name="item", reset_less=True)
        ends = Signal(name="item_last", reset_less=True)
        index = Signal(range(max(n, 2)), name="word_index")
        final = Const(1) if n == 1 else index == n - 1
        m.d.comb += [self.o.payload.data.eq(item[:width]),
                     self.o.payload.last.eq(ends & final),
                     self.i.ready.eq(~self.o.valid | (self.o.ready & final)),
                     self.busy.eq(self.o.valid)]
        with m.If(self.o.valid & self.o.ready):
            with m.If(final):
                m.d.sync += self.o.valid.eq(0)
            with m.Else():
                m.d.sync += [item.eq(item >> width), index.eq(index + 1)]
        with m.If(self.i.valid & self.i.ready):
            m.d.sync += [item.eq(Value.cast(self.i.payload.data)),
                         ends.eq(self.i.payload.last), index.eq(0), self.o.valid.eq(1)]
        return m


class AxiStreamShader(wiring.Component):
    """The shading module behind AXI4-Stream ports: a drop-in IP core.

    Parameters
    ----------
    cfg : ShaderConfig, or its parameters as keywords
        The shading module's (:class:`~hshade.hdl.shader.ShadingModule`):
        ``width``, ``height`` (the buffers), ``normalize``, ``vertex_fifo``,
        ``subpixel_bits``, ``pixel_interval``, ``light_units``,
        ``diffuse_limit``.
    tdata_width : int (keyword)
        Bits of ``m_axis_frag_tdata`` and ``m_axis_frame_tdata``: 32, 64 or
        128 (the command port is 32 bits).

    A triangle command's body words follow ``subpixel_bits``
    (:func:`body_words`). A fragment is one ``m_axis_frag`` word only at 128
    bits, so ``pixel_interval=1`` keeps its rate there; at 32 or 64 bits the
    port takes a fragment every 3 or 2 cycles.

    Members (flat ports, AXI4-Stream names)
    -------
    s_axis_cmd_tdata : In(32)
    s_axis_cmd_tvalid : In(1)
    s_axis_cmd_tready : Out(1)
    s_axis_cmd_tlast : In(1)
        Command words (the module's description).
    m_axis_frag_tdata : Out(tdata_width)
    m_axis_frag_tvalid : Out(1)
    m_axis_frag_tready : In(1)
    m_axis_frag_tlast : Out(1)
        Every fragment, in command order; ``tlast`` on each one's last word.
    m_axis_frame_tdata : Out(tdata_width)
    m_axis_frame_tvalid : Out(1)
    m_axis_frame_tready : In(1)
    m_axis_frame_tlast : Out(1)
        The buffers after a READ_OUT, in raster order; ``tlast`` on the
        last word of its last pixel (one packet a READ_OUT).
    status : Out(axis_status_layout())
        A sideband, valid on every cycle (no handshake).
    """
    def __init__(self, cfg=None, *, tdata_width=32, **params):
        check_tdata_width(tdata_width)
        self.cfg = cfg = ShaderConfig.make(cfg, **params)
        self.shader = ShadingModule(cfg)
        self.width, self.height, self.tdata_width = cfg.width, cfg.height, tdata_width
        self.normalize = cfg.normalize
        self.deframer = CommandDeframer(subpixel_bits=cfg.subpixel_bits)
        self.frag_words = WordSerializer(shape=self.shader.frag.payload.shape(),
                                         tdata_width=tdata_width)
        self.frame_words = WordSerializer(shape=FRAME_OUT_LAYOUT,
                                          tdata_width=tdata_width)
        super().__init__({
            **axis_members("s_axis_cmd", master=False, tdata_width=WORD_BITS),
            **axis_members("m_axis_frag", master=True, tdata_width=tdata_width),
            **axis_members("m_axis_frame", master=True, tdata_width=tdata_width),
            "status": Out(axis_status_layout()),
        })

    def elaborate(self, platform):
        m = Module()
        m.submodules.shader = shader = self.shader
        m.submodules.deframer = deframer = self.deframer
        m.submodules.frag_words = frag_words = self.frag_words
        m.submodules.frame_words = frame_words = self.frame_words
        wiring.connect(m, deframer.o, shader.cmd)
        cmd = axis_port(self, "s_axis_cmd")
        m.d.comb += [
            deframer.i.payload.data.eq(cmd.tdata),
            deframer.i.payload.last.eq(cmd.tlast),
            deframer.i.valid.eq(cmd.tvalid),
            cmd.tready.eq(deframer.i.ready),
        ]
        for port, ser, ends, prefix in ((shader.frag, frag_words, Const(1), "m_axis_frag"),
                                        (shader.frame, frame_words, shader.frame_last,
                                         "m_axis_frame")):
            axis = axis_port(self, prefix)
            m.d.comb += [
                ser.i.payload.data.eq(port.payload), ser.i.payload.last.eq(ends),
                ser.i.valid.eq(port.valid), port.ready.eq(ser.i.ready),
                axis.tdata.eq(ser.o.payload.data),
                axis.tlast.eq(ser.o.payload.last),
                axis.tvalid.eq(ser.o.valid),
                ser.o.ready.eq(axis.tready),
            ]
        m.d.comb += [
            self.status.shader.eq(shader.status),
            self.status.cmd_errors.eq(deframer.errors),
            self.status.cmd_error.eq(deframer.error),
            self.status.busy.eq(shader.status.busy | deframer.busy | frag_words.busy
                                | frame_words.busy | shader.frag.valid | shader.frame.valid),
        ]
        return m
