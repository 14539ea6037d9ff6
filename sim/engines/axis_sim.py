"""A driver of the AXI4-Stream top (:class:`~hshade.hdl.axis.AxiStreamShader`)
in the Amaranth simulator.

:func:`run_axis` drives it with random gaps on the command port and random
``tready`` pauses on both output ports, checking the AXI4-Stream rule on
them (a word refused stays offered, unchanged), and returns the fragments
and frame pixels decoded from the words, with their ``tlast`` and cycles.
:func:`measure` compares its cycles with the native module's.
"""

import random
import sys
from dataclasses import dataclass, field

from amaranth.hdl import Fragment
from amaranth.sim import Simulator

from ...hdl.axis import AxiStreamShader, axis_port
from ...hdl.pipeline import CheckInvariants
from ...hdl.shader import ShadingModule
from ...formats import ShaderConfig
from ...model.shader import OP_READ_OUT, shade
from ..host.commands import prepare
from ..host.payloads import unpack
from ..host.words import items_of_words, to_beats
from .driver import Source, drive
from .harness import CosimMismatch, HeldOutput, maybe_vcd
from .runs import hang_window
from .shader_sim import run_shader


__all__ = ["AxisRun", "run_axis", "measure"]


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
    refused stays offered as it was. A word taken, ``(tdata, tlast,
    cycle)``, goes to ``record``."""
    def __init__(self, dut, prefix, rng, stall, what, record, label):
        port = axis_port(dut, prefix)
        self.valid, self.ready, self.tdata, self.tlast = (port.tvalid, port.tready, port.tdata,
                                                          port.tlast)
        self.rng, self.stall, self.record, self.label = rng, stall, record, label
        self.output = HeldOutput(f"{what} word")

    def take(self, ctx, cycle):
        ready = self.rng.random() >= self.stall
        ctx.set(self.ready, ready)
        valid = ctx.get(self.valid)
        beat = (ctx.get(self.tdata), ctx.get(self.tlast)) if valid else None
        beat = self.output.take(valid, beat, ready, self.label, cycle)
        if beat is None:
            return False
        self.record.append((*beat, cycle))
        return True


def run_axis(dut, beats, *, gap=0.0, stall=0.0, frame_stall=0.0, seed=0, max_cycles=None,
             name="axis", vcd=None):
    """Send ``beats`` (``(word, last)`` pairs, :func:`to_beats`) into an
    :class:`~hshade.hdl.axis.AxiStreamShader` ``dut``, with ``tvalid`` low
    with probability ``gap`` on each cycle and each output's ``tready`` low
    with probability ``stall`` (fragments) or ``frame_stall`` (frame), all
    drawn from ``seed``. Ends when every word has been taken and the top is
    idle (``status.busy`` low, no word offered); fails with
    :class:`~hshade.sim.engines.harness.CosimMismatch` when nothing has moved for
    the shading module's hang window (plus the words a command and an item
    take), or at ``max_cycles``."""
    rng = random.Random(seed)
    run = AxisRun()
    sinks = [_Sink(dut, "m_axis_frag", random.Random(rng.random()), stall, "fragment",
                   run.frag_words, name),
             _Sink(dut, "m_axis_frame", random.Random(rng.random()), frame_stall, "frame",
                   run.frame_words, name)]
    source_rng = random.Random(rng.random())
    shader = dut.shader
    window = hang_window(dut.width, dut.height, stall16=int(stall * 65536),
                         frame_stall16=int(frame_stall * 65536),
                         vertex_fifo=shader.vertex.fifo_depth, normalize=dut.normalize)
    window += 4 * (dut.frag_words.words + dut.frame_words.words + 16)
    frag_shape = shader.frag.payload.shape()
    frame_shape = dut.frame_words.shape

    def put(ctx, beat):
        ctx.set(dut.s_axis_cmd_tdata, beat[0])
        ctx.set(dut.s_axis_cmd_tlast, beat[1])
    source = Source(dut.s_axis_cmd_tvalid, dut.s_axis_cmd_tready, put, beats,
                    gap=lambda: source_rng.random() < gap)
    run.word_cycles = source.cycles

    def guard(cycle, last):
        if max_cycles is not None and cycle >= max_cycles:
            raise CosimMismatch(f"{name}: max_cycles ({max_cycles}) reached at word "
                                f"{source.sent} of {len(beats)}")
        if cycle - last > window:
            raise CosimMismatch(f"{name}: stuck at cycle {cycle} (nothing taken for "
                                f"{window} cycles): {source.sent} of {len(beats)} words sent, "
                                f"{len(run.frag_words)} fragment and "
                                f"{len(run.frame_words)} frame words taken")

    def idle(ctx, offer):
        return (source.done and not ctx.get(dut.m_axis_frag_tvalid)
                and not ctx.get(dut.m_axis_frame_tvalid) and not ctx.get(dut.status.busy))

    async def bench(ctx):
        run.cycles = await drive(ctx, source, sinks, guard=guard, idle=idle)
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
    (:func:`~hshade.sim.engines.shader_sim.run_shader`) and through the AXI4-Stream
    top at each of ``tdata_widths`` (:func:`run_axis`), with no gap and no
    stall, both checked against the model. Returns rows of dicts."""
    _, _, commands = prepare(scene, mode, size)
    if read_out:
        commands = commands + [{"op": OP_READ_OUT, "body": {}}]
    model = shade(commands, ShaderConfig(width=size, height=size))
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
    args = sys.argv[1:]
    read_out = "--read-out" in args
    args = [a for a in args if a != "--read-out"]
    if len(args) > 3:
        sys.exit("usage: python -m hshade.sim.engines.axis_sim [SCENE [MODE [SIZE]]] [--read-out]")
    scene, mode, size = (args + ["square10", "gouraud", "64"][len(args):])[:3]
    result = measure(scene, mode, int(size), read_out=read_out)
    print(f"{result['scene']} {result['mode']} {result['size']}x{result['size']}"
          f"{' + READ_OUT' if read_out else ''}: {result['commands']} commands, "
          f"{result['fragments']} fragments")
    for row in result["rows"]:
        words = "" if row["words"] is None else f", {row['words']} command words"
        print(f"  {row['top']:<22} {row['cycles']:>6} cycles{words}")
