"""The host's side of the word interface (:mod:`hshade.hdl.axis`), and a
driver of the AXI4-Stream top in the Amaranth simulator.

:func:`to_words` packs commands (the dicts that the ``cmd`` stream, the
model and both engines take) into 32-bit words through the same layouts as
the RTL: :class:`~hshade.hdl.axis.CommandHeader` and the members of
``COMMAND_LAYOUT.body``, by :func:`~hshade.sim.harness.pack`, which places
each field at its layout offset. :func:`from_words` is its inverse, so that
a word stream goes to the model as ``shade(from_words(words))``.
:func:`item_words` and :func:`items_of_words` do the same for a wide item
(a fragment, a frame pixel) in ``tdata_width``-bit words.

:func:`run_axis` drives :class:`~hshade.hdl.axis.AxiStreamShader` with
random gaps on the command port and random ``tready`` pauses on both
output ports, checking the AXI4-Stream rule on them (a word refused stays
offered, unchanged), and returns the fragments and frame pixels decoded
from the words, with their ``tlast`` and cycles.
"""

import numbers
import random
from dataclasses import dataclass, field

from amaranth.hdl import Fragment, Shape
from amaranth.lib import data
from amaranth.sim import Simulator

from ..hdl.axis import (BODY_MEMBER, HEADER_MAGIC, WORD_BITS, axis_port, body_layouts,
                        body_words, CommandHeader, words_of)
from ..hdl.pipeline import CheckInvariants
from ..hdl.shader import Op
from .harness import CosimMismatch, maybe_vcd, pack, unpack
from .shader_sim import hang_window


__all__ = ["TLAST_MODES", "header_word", "command_words", "to_words", "to_beats", "commands_of",
           "from_words", "item_words", "items_of_words", "AxisRun", "run_axis", "measure"]

_HEADER = data.Layout.cast(CommandHeader)
_MASK = (1 << WORD_BITS) - 1

#: The body of a command given without one, as the ``cmd`` port's zero
#: body: a CLEAR of the tile at (0, 0), the frame's own; a READ_OUT that
#: keeps the buffers.
_NO_BODY = {Op.CLEAR: {"x": 0, "y": 0}, Op.READ_OUT: {"clear": 0}}

#: Where :func:`to_beats` puts ``tlast``: on each command's last word, or
#: only on the stream's last word (a DMA engine's one packet).
TLAST_MODES = ("command", "stream")


def header_word(op, length=None, *, magic=HEADER_MAGIC, reserved=0, subpixel_bits=0):
    """The header word of a command of ``op`` (its own body length, for a
    module with ``subpixel_bits``, unless ``length`` is given: a test's bad
    header)."""
    op = Op(op)
    length = body_words(subpixel_bits)[op] if length is None else length
    return pack(_HEADER, {"op": op.value, "reserved": reserved, "length": length,
                          "magic": magic})


def command_words(command, *, subpixel_bits=0):
    """The words of one command: its header and its body's words (positions
    with ``subpixel_bits``)."""
    op = Op(command["op"])
    words = [header_word(op, subpixel_bits=subpixel_bits)]
    member = BODY_MEMBER[op]
    if member is not None:
        raw = pack(body_layouts(subpixel_bits)[op], command["body"].get(member, _NO_BODY.get(op)),
                   path=f"body.{member}")
        words += [(raw >> (WORD_BITS * k)) & _MASK for k in range(body_words(subpixel_bits)[op])]
    return words


def to_words(commands, *, subpixel_bits=0):
    """The word stream of ``commands``, one after the other."""
    return [w for command in commands
            for w in command_words(command, subpixel_bits=subpixel_bits)]


def to_beats(commands, *, tlast="command", subpixel_bits=0):
    """``(word, last)`` of each word of ``commands``: ``tlast`` on the last
    word of each command (``"command"``) or of the stream (``"stream"``)."""
    if tlast not in TLAST_MODES:
        raise ValueError(f"tlast must be one of {', '.join(TLAST_MODES)}, not {tlast!r}")
    beats = []
    for command in commands:
        words = command_words(command, subpixel_bits=subpixel_bits)
        beats += [(w, int(tlast == "command" and k == len(words) - 1))
                  for k, w in enumerate(words)]
    if beats and tlast == "stream":
        beats[-1] = (beats[-1][0], 1)
    return beats


def from_words(words, *, subpixel_bits=0):
    """The commands of a well-formed word stream (inverse of
    :func:`to_words`); raises ``ValueError`` at a bad header or a stream
    that ends inside a command, naming the word."""
    layouts, lengths = body_layouts(subpixel_bits), body_words(subpixel_bits)
    commands, k = [], 0
    while k < len(words):
        head = unpack(_HEADER, words[k])
        if head["magic"] != HEADER_MAGIC or head["reserved"] != 0:
            raise ValueError(f"word {k} ({words[k]:#010x}) is not a command header")
        op = Op(head["op"])
        if head["length"] != lengths[op]:
            raise ValueError(f"word {k}: a {op.name} has {lengths[op]} body words, "
                             f"not {head['length']}")
        body = words[k + 1:k + 1 + lengths[op]]
        if len(body) != lengths[op]:
            raise ValueError(f"word {k}: the stream ends inside a {op.name}")
        member = BODY_MEMBER[op]
        raw = sum(w << (WORD_BITS * j) for j, w in enumerate(body))
        commands.append({"op": op.value, "body": {} if member is None else
                         {member: unpack(layouts[op], raw & ((1 << layouts[op].size) - 1))}})
        k += 1 + lengths[op]
    return commands


def commands_of(stream, *, subpixel_bits=0):
    """``stream`` as command payloads: a list of them as it is, or a word
    stream (integers, as :func:`to_words` makes it) decoded by
    :func:`from_words`. Both engines of the whole module take either (the
    model, which does not depend on the RTL's layouts, takes
    ``from_words(words)``)."""
    stream = list(stream)
    if stream and all(isinstance(w, numbers.Integral) for w in stream):
        return from_words([int(w) for w in stream], subpixel_bits=subpixel_bits)
    return stream


def item_words(shape, item, tdata_width=32):
    """The words of one item (a dict, or raw bits if an int) of layout
    ``shape``, least significant first, as a
    :class:`~hshade.hdl.axis.WordSerializer` sends them."""
    raw = item if isinstance(item, int) else pack(shape, item)
    return [(raw >> (tdata_width * k)) & ((1 << tdata_width) - 1)
            for k in range(words_of(_bits(shape), tdata_width))]


def items_of_words(shape, words, tdata_width=32):
    """The items (dicts) of a word stream of layout ``shape`` items."""
    n = words_of(_bits(shape), tdata_width)
    if len(words) % n:
        raise ValueError(f"{len(words)} words are not whole items of {n} words")
    return [unpack(shape, sum(w << (tdata_width * j) for j, w in enumerate(words[k:k + n])))
            for k in range(0, len(words), n)]


def _bits(shape):
    return shape.size if isinstance(shape, data.Layout) else Shape.cast(shape).width


@dataclass
class AxisRun:
    """What :func:`run_axis` saw on the AXI4-Stream top's ports."""
    fragments: list = field(default_factory=list)
    frames: list = field(default_factory=list)
    frag_words: list = field(default_factory=list)    # (tdata, tlast, cycle)
    frame_words: list = field(default_factory=list)   # (tdata, tlast, cycle)
    word_cycles: list = field(default_factory=list)   # cycle each command word was taken
    cycles: int = 0                                  # until the top was idle again
    status: dict = None


class _Sink:
    """A master port taken with random ``tready`` pauses, checked: a word
    refused stays offered as it was."""
    def __init__(self, dut, prefix, rng, stall, what):
        port = axis_port(dut, prefix)
        self.valid, self.ready, self.tdata, self.tlast = (port.tvalid, port.tready, port.tdata,
                                                          port.tlast)
        self.rng, self.stall, self.what = rng, stall, what
        self.held = None

    def take(self, ctx, label, cycle):
        ready = self.rng.random() >= self.stall
        ctx.set(self.ready, ready)
        valid = ctx.get(self.valid)
        beat = (ctx.get(self.tdata), ctx.get(self.tlast)) if valid else None
        if self.held is not None and beat != self.held:
            raise CosimMismatch(f"{label}: cycle {cycle}: a refused {self.what} word changed "
                                f"({self.held} -> {beat})")
        self.held = None
        if beat is None:
            return None
        if ready:
            return beat
        self.held = beat
        return None


def run_axis(dut, beats, *, gap=0.0, stall=0.0, frame_stall=0.0, seed=0, max_cycles=None,
             name="axis", vcd=None):
    """Send ``beats`` (``(word, last)`` pairs, :func:`to_beats`) into an
    :class:`~hshade.hdl.axis.AxiStreamShader` ``dut``, with ``tvalid`` low
    with probability ``gap`` on each cycle and each output's ``tready`` low
    with probability ``stall`` (fragments) or ``frame_stall`` (frame), all
    drawn from ``seed``. Ends when every word has been taken and the top is
    idle (``status.busy`` low, no word offered); fails with
    :class:`~hshade.sim.harness.CosimMismatch` when nothing has moved for
    the shading module's hang window (plus the words a command and an item
    take), or at ``max_cycles``."""
    rng = random.Random(seed)
    frags = _Sink(dut, "m_axis_frag", random.Random(rng.random()), stall, "fragment")
    frame = _Sink(dut, "m_axis_frame", random.Random(rng.random()), frame_stall, "frame")
    source = random.Random(rng.random())
    shader = dut.shader
    window = hang_window(dut.width, dut.height, stall16=int(stall * 65536),
                         frame_stall16=int(frame_stall * 65536),
                         vertex_fifo=shader.vertex.fifo_depth, normalize=dut.normalize)
    window += 4 * (dut.frag_words.words + dut.frame_words.words + 16)
    frag_shape = shader.frag.payload.shape()
    frame_shape = dut.frame_words.shape
    run = AxisRun()

    async def bench(ctx):
        sent, cycle, last = 0, 0, -1
        while True:
            if max_cycles is not None and cycle >= max_cycles:
                raise CosimMismatch(f"{name}: max_cycles ({max_cycles}) reached at word {sent} "
                                    f"of {len(beats)}")
            if cycle - last > window:
                raise CosimMismatch(f"{name}: stuck at cycle {cycle} (nothing taken for "
                                    f"{window} cycles): {sent} of {len(beats)} words sent, "
                                    f"{len(run.frag_words)} fragment and "
                                    f"{len(run.frame_words)} frame words taken")
            offer = sent < len(beats) and source.random() >= gap
            ctx.set(dut.s_axis_cmd_tvalid, offer)
            if offer:
                ctx.set(dut.s_axis_cmd_tdata, beats[sent][0])
                ctx.set(dut.s_axis_cmd_tlast, beats[sent][1])
            if (sent == len(beats) and not ctx.get(dut.m_axis_frag_tvalid)
                    and not ctx.get(dut.m_axis_frame_tvalid) and not ctx.get(dut.status.busy)):
                break
            for sink, record in ((frags, run.frag_words), (frame, run.frame_words)):
                beat = sink.take(ctx, name, cycle)
                if beat is not None:
                    record.append((*beat, cycle))
                    last = cycle
            if offer and ctx.get(dut.s_axis_cmd_tready):
                run.word_cycles.append(cycle)
                sent += 1
                last = cycle
            await ctx.tick()
            cycle += 1
        run.cycles = cycle
        run.status = unpack(dut.status.shape(), ctx.get(dut.status.as_value()))

    sim = Simulator(Fragment.get(dut, CheckInvariants()))
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    with maybe_vcd(sim, name, vcd):
        sim.run()
    tw = dut.tdata_width
    run.fragments = items_of_words(frag_shape, [w for w, _, _ in run.frag_words], tw)
    run.frames = items_of_words(frame_shape, [w for w, _, _ in run.frame_words], tw)
    return run


def measure(scene="square10", mode="gouraud", size=64, *, read_out=False,
            tdata_widths=(32, 64, 128)):
    """Cycles of one frame of ``scene`` through the native module
    (:func:`~hshade.sim.shader_sim.run_shader`) and through the AXI4-Stream
    top at each of ``tdata_widths`` (:func:`run_axis`), with no gap and no
    stall, both checked against the model. Returns rows of dicts."""
    from ..hdl.axis import AxiStreamShader
    from ..hdl.shader import ShadingModule
    from ..model.shader import OP_READ_OUT, ShaderParams, shade
    from .render import prepare
    from .shader_sim import run_shader
    _, _, commands = prepare(scene, mode, size)
    if read_out:
        commands = commands + [{"op": OP_READ_OUT, "body": {}}]
    model = shade(commands, ShaderParams(width=size, height=size))
    frames = [p for frame in model.frames for p in frame]
    native = run_shader(ShadingModule(width=size, height=size), commands)
    if native.fragments != model.fragments or native.frames != frames:
        raise CosimMismatch(f"measure: the native module differs from the model on {scene}")
    rows = [{"top": "native", "cycles": native.cycles, "words": None}]
    for tw in tdata_widths:
        run = run_axis(AxiStreamShader(width=size, height=size, tdata_width=tw),
                       to_beats(commands), name=f"measure_{tw}")
        if run.fragments != model.fragments or run.frames != frames:
            raise CosimMismatch(f"measure: the AXI4-Stream top ({tw}) differs from the model")
        rows.append({"top": f"axi-stream, tdata {tw}", "cycles": run.cycles,
                     "words": len(run.word_cycles)})
    return {"scene": scene, "mode": mode, "size": size, "read_out": read_out,
            "commands": len(commands), "fragments": len(model.fragments), "rows": rows}


if __name__ == "__main__":
    import sys
    args = sys.argv[1:]
    read_out = "--read-out" in args
    args = [a for a in args if a != "--read-out"]
    if len(args) > 3:
        sys.exit("usage: python -m hshade.sim.words [SCENE [MODE [SIZE]]] [--read-out]")
    scene, mode, size = (args + ["square10", "gouraud", "64"][len(args):])[:3]
    result = measure(scene, mode, int(size), read_out=read_out)
    print(f"{result['scene']} {result['mode']} {result['size']}x{result['size']}"
          f"{' + READ_OUT' if read_out else ''}: {result['commands']} commands, "
          f"{result['fragments']} fragments")
    for row in result["rows"]:
        words = "" if row["words"] is None else f", {row['words']} command words"
        print(f"  {row['top']:<22} {row['cycles']:>6} cycles{words}")
