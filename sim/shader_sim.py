"""Drive the shading module in the Amaranth simulator.

:func:`run_shader` feeds a command stream into ``cmd`` (each command offered
until the module takes it), takes ``frag`` and ``frame`` with random stalls
(``frag.ready`` low with probability ``stall``, ``frame.ready`` with
``frame_stall``, each from its own :class:`Xorshift` stream of the seed),
checks that a refused output keeps its payload, and records when each
command was taken and each fragment and frame word left, for the
per-polygon cycle report (:func:`polygon_report`). The Verilator engine
(:mod:`hshade.sim.verilator_shader`) does the same cycle for cycle, so the
two engines' runs compare exactly.

A run has no fixed length: it fails (:class:`ShaderHang`) when nothing has
been taken -- no command, no fragment, no frame word -- for
:func:`hang_window` cycles, which is derived from the module's pipeline and
the stall probabilities, or when it reaches an optional ``max_cycles``. A
:class:`ResetPoint` resets the module in the middle of a run.
"""

import functools
import sys
import time
from dataclasses import dataclass, field

from amaranth.hdl import Fragment, ResetInserter, Signal, Value
from amaranth.sim import Simulator

from ..hdl.depth import DepthUnit
from ..hdl.light import LightUnit
from ..hdl.pipeline import CheckInvariants
from ..hdl.raster import Rasterizer, TriangleSetup
from ..hdl.vertex import MAX_PASSES
from .harness import pack, unpack, CosimMismatch, maybe_vcd, refusal_cycles


__all__ = ["ShaderRun", "ResetPoint", "ShaderHang", "Xorshift", "quiet_cycles", "hang_window",
           "threshold16", "hang_message", "unreached_message", "run_shader", "polygon_report",
           "Progress"]


@dataclass
class ShaderRun:
    fragments: list = field(default_factory=list)
    frag_cycles: list = field(default_factory=list)
    frames: list = field(default_factory=list)
    frame_cycles: list = field(default_factory=list)  # cycle each frame word was taken
    cmd_cycles: list = field(default_factory=list)    # cycle each command was taken
    cycles: int = 0                                  # until the module was idle again
    status: dict = None
    phong: list = field(default_factory=list)        # per polygon: the vertex stage's decision
    seconds: float = 0.0                             # wall time of the simulation itself


class ShaderHang(CosimMismatch):
    """A run of the shading module that took nothing for :func:`hang_window`
    cycles, or reached its ``max_cycles``."""


class Xorshift:
    """The stall generator of the C++ drivers (xorshift64*, 16-bit draws), so
    that the Amaranth simulator and Verilator stall on the same cycles and
    their cycle counts can be compared exactly.

    Each output has a stream of its own (``stream``: ``"frag"`` or
    ``"frame"``), so that stalls on one do not move the other's: the frame
    stream starts from the frag stream's state times an odd constant,
    which for every seed is another state, and never 0."""
    MASK = (1 << 64) - 1
    STREAMS = {"frag": 1, "frame": 0x9E3779B97F4A7C15}

    def __init__(self, seed, stream="frag"):
        if stream not in self.STREAMS:
            raise ValueError(f"stream must be one of {', '.join(self.STREAMS)}, not {stream!r}")
        self.state = ((seed * 2 + 1) * self.STREAMS[stream]) & self.MASK

    def draw16(self):
        x = self.state
        x ^= x >> 12
        x ^= (x << 25) & self.MASK
        x ^= x >> 27
        self.state = x
        return ((x * 2685821657736338717) & self.MASK) >> 48


class Progress:
    """A one-line progress bar on stderr, shown only once a run has taken
    more than a second, and only on a terminal."""
    def __init__(self, total, label, stream=None):
        # sys.stderr as it is now, not at import: a caller (pytest's capture,
        # a GUI) may have replaced it since
        stream = sys.stderr if stream is None else stream
        self.total, self.label, self.stream = max(1, total), label, stream
        self.start = time.monotonic()
        self.shown = False
        self.enabled = stream.isatty()

    def update(self, done):
        if not self.enabled or time.monotonic() - self.start < 1.0:
            return
        frac = min(1.0, done / self.total)
        bar = "#" * int(30 * frac)
        self.stream.write(f"\r{self.label} [{bar:<30}] {100 * frac:5.1f}%")
        self.stream.flush()
        self.shown = True

    def close(self):
        if self.shown:
            self.stream.write("\n")


@dataclass(frozen=True)
class ResetPoint:
    """Where :func:`run_shader` resets the module in the middle of its run:
    once ``fragments`` fragments have been taken, ``frag.ready`` is held low
    for ``jam`` more cycles (so that every pipeline step fills up), then the
    module is reset for one cycle and ``commands`` are run from the start."""
    fragments: int
    jam: int = 0
    commands: tuple = ()

    def __post_init__(self):
        for name in ("fragments", "jam"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise ValueError(f"ResetPoint: {name} must be a whole number >= 0, not {value!r}")
        object.__setattr__(self, "commands", tuple(self.commands))


#: Triangles held between the vertex stage's FIFO and the set-up: the vertex
#: stage's output register and the skid buffer's two registers.
HANDOFF_TRIANGLES = 3
#: Triangles held in the walker: its record buffer and its row step.
WALKER_TRIANGLES = 2
#: The skid buffers on the way from ``cmd`` to ``frag`` (one cycle each).
SKID_CYCLES = 3


@functools.lru_cache(maxsize=None)
def _light_timing(normalize):
    """A light unit's latency (which comes from a build of it) and
    initiation interval. The unit asked is elaborated, so that it does not
    warn as an Elaboratable never used."""
    unit = LightUnit(normalize=normalize)
    Fragment.get(unit, None)
    return unit.latency, unit.initiation_interval


def quiet_cycles(width, height, *, vertex_fifo=16, normalize=True):
    """A bound on how long the shading module can work without taking a
    command or offering an output: the start of a stretch between two
    takes, up to the next output offered.

    It is the sum of

    - the way through: the vertex stage's passes and light unit, the skid
      buffers, the rasterizer, the pixel light unit and the depth unit
      (their latencies), from a command taken to its first fragment;
    - a CLEAR: ``width * height`` cycles, one address a cycle;
    - the triangles that can be inside at once, each walked without a
      pixel: they pass the vertex stage (its passes), the set-up (its
      initiation interval) and the walker (a cycle per row, clipped to the
      viewport, and one to load) in turn, so ``T`` of them take at most
      the sum of those stage times plus ``T - 1`` times the longest. ``T``
      counts one triangle per register that can hold one: the vertex FIFO,
      the hand-off to the set-up, each of the set-up's steps, the walker's
      two.
    """
    light_a, interval_a = _light_timing(False)     # the vertex stage's
    light_b, _ = _light_timing(normalize)
    through = (MAX_PASSES * interval_a + light_a + SKID_CYCLES + Rasterizer.latency + light_b
               + DepthUnit.latency)
    stages = (MAX_PASSES * interval_a, TriangleSetup.initiation_interval, height + 1)
    triangles = vertex_fifo + HANDOFF_TRIANGLES + Rasterizer.setup_latency + WALKER_TRIANGLES
    return through + width * height + sum(stages) + (triangles - 1) * max(stages)


def hang_window(width, height, *, stall16=0, frame_stall16=0, vertex_fifo=16, normalize=True):
    """The cycles without progress (no command, fragment or frame word
    taken) after which a run of the shading module is stuck.

    Between two takes the module first works with no output offered, at
    most :func:`quiet_cycles` (an output's ``ready`` does not hold it back
    while the output offers nothing), then offers an output, which is
    refused at most :func:`refusal_cycles` in a row (the two outputs never
    both wait, so the likelier refusal counts). The window is twice the
    quiet bound, the margin for the cycles of the hand-offs between blocks
    that the sum of latencies leaves out, plus that refusal run. The
    probabilities are the 16-bit thresholds the drivers compare their draws
    with.
    """
    quiet = quiet_cycles(width, height, vertex_fifo=vertex_fifo, normalize=normalize)
    return 2 * quiet + refusal_cycles(max(stall16, frame_stall16))


def threshold16(name, value):
    """The 16-bit threshold of a stall probability, which must be in 0..1."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= 1:
        raise ValueError(f"{name} must be a probability in 0..1, not {value!r}")
    return int(value * 65536)


def hang_message(label, reason, *, cycle, sent, total, fragments, words, last):
    """The message of a :class:`ShaderHang`, the same from both engines."""
    since = "the start" if last < 0 else f"cycle {last}"
    return (f"{label}: {reason} at cycle {cycle}: {sent} of {total} commands sent, "
            f"{fragments} fragments and {words} frame words taken; last progress at {since}")


def unreached_message(label, fragments, stop):
    """The message of a run that ended before its :class:`ResetPoint`, the
    same from both engines."""
    return (f"{label}: idle after {fragments} fragments, so the reset point ({stop} "
            f"fragments) was never reached")


class _StalledOutput:
    """An output stream taken with random stalls: ``ready`` drawn each cycle
    from the output's own :class:`Xorshift` stream, and a check that a
    refused payload stays offered as it was."""

    def __init__(self, port, rng, stall16, what):
        self.port, self.rng, self.stall16, self.what = port, rng, stall16, what
        self.payload = Value.cast(port.payload)
        self.ready = None        # as last set: set again only when it changes
        self.held = None         # the payload refused on the last cycle

    def take(self, ctx, valid, label, cycle, refuse=False):
        """Draw this cycle's ``ready`` (and hold it low anyway if
        ``refuse``); return the raw payload taken, or None."""
        ready = self.rng.draw16() >= self.stall16 and not refuse
        if ready != self.ready:
            ctx.set(self.port.ready, ready)
            self.ready = ready
        if self.held is not None and (not valid or ctx.get(self.payload) != self.held):
            raise CosimMismatch(f"{label}: cycle {cycle}: a stalled {self.what} changed")
        self.held = None
        if not valid:
            return None
        raw = ctx.get(self.payload)
        if ready:
            return raw
        self.held = raw
        return None


def run_shader(dut, commands, *, stall=0.0, frame_stall=0.0, seed=0, n_fragments=None,
               max_cycles=None, name="shader", vcd=None, progress=None, reset=None):
    """Run ``commands`` (payloads, or the words of
    :func:`~hshade.sim.words.to_words`) through ``dut`` (a ShadingModule).

    ``stall`` and ``frame_stall`` are the probabilities that ``frag.ready``
    and ``frame.ready`` are low on a cycle (0..1, the draws of ``seed``'s
    two :class:`Xorshift` streams). The run ends when every command has
    been taken and the module is idle (``status.busy`` low, no fragment or
    frame word pending). It fails with :class:`ShaderHang` when nothing has
    been taken for :func:`hang_window` cycles, or at ``max_cycles`` (None:
    no limit). ``n_fragments`` (if given) is only used for the progress bar.

    With ``reset`` (a :class:`ResetPoint`), ``dut`` gets a reset input and
    ``commands`` run only until ``reset.fragments`` fragments have been
    taken and ``reset.jam`` more cycles with ``frag.ready`` low have passed
    (the stalls before are the same ``stall``/``seed`` stream as the rest of
    the run; the hang detector is off during the jam, which ends by
    itself); then ``cmd.valid`` drops, the module is reset for exactly one
    cycle, must be idle right after, and ``reset.commands`` run from the
    start as an ordinary run. The returned :class:`ShaderRun` then reports
    only what happens after the reset: its fragments, frame words, commands
    and Phong decisions, with cycles counted from the first cycle after the
    reset; ``n_fragments`` is that part's count, and ``max_cycles`` bounds
    each part (the first, plus the jam). If ``commands`` are done before the
    reset point, that is a :class:`CosimMismatch`.
    """
    from .words import commands_of
    stall16, frame_stall16 = threshold16("stall", stall), threshold16("frame_stall", frame_stall)
    if reset is not None and not isinstance(reset, ResetPoint):
        raise TypeError(f"reset must be a ResetPoint or None, not {reset!r}")
    commands = commands_of(commands, subpixel_bits=dut.subpixel_bits)
    window = hang_window(dut.width, dut.height, stall16=stall16, frame_stall16=frame_stall16,
                         vertex_fifo=dut.vertex.fifo_depth, normalize=dut.normalize)
    frags = _StalledOutput(dut.frag, Xorshift(seed), stall16, "fragment")
    words = _StalledOutput(dut.frame, Xorshift(seed, "frame"), frame_stall16, "frame word")
    cmd_shape = dut.cmd.payload.shape()
    frag_shape = dut.frag.payload.shape()
    frame_shape = dut.frame.payload.shape()
    expected = n_fragments if n_fragments is not None else 0

    after = commands if reset is None else reset.commands    # the part the run reports
    before = 0 if reset is None else reset.fragments + len(commands)     # for the progress bar
    run = ShaderRun()
    cmd_payload = Value.cast(dut.cmd.payload)
    bar = Progress(before + expected + len(after), f"{name}") if progress else None
    vertex_out = dut.vertex.o      # watched for the per-polygon Phong decision
    rst = Signal()

    async def drive(ctx, cmds, record, limit, label, stop=None, done=0):
        """One part of the run: offer ``cmds`` and note what comes out in
        ``record`` until the module is idle, or (``stop``, a ResetPoint) until
        that point has passed; return the cycles it took. ``limit`` is the
        part's max_cycles (or None), ``done`` what the progress bar counts
        from."""
        raws = [pack(cmd_shape, c) for c in cmds]
        sent = 0
        cycle = 0
        last = -1          # the last cycle anything was taken
        frags.held = words.held = None          # a reset drops what was refused
        # the cycle the reset point's last fragment was taken (-1: at the start)
        jammed = -1 if stop is not None and stop.fragments == 0 else None

        def stuck(reason):
            return ShaderHang(hang_message(
                label, reason, cycle=cycle, sent=sent, total=len(raws),
                fragments=len(record.fragments), words=len(record.frames), last=last))

        while True:
            if limit is not None and cycle >= limit:
                raise stuck(f"max_cycles ({limit}) reached")
            if jammed is None and cycle - last > window:
                raise stuck(f"stuck (nothing taken for {window} cycles)")
            if jammed is not None and cycle - jammed > stop.jam:
                return cycle
            offer = sent < len(raws)
            ctx.set(dut.cmd.valid, offer)
            if offer:
                ctx.set(cmd_payload, raws[sent])
            f_valid = ctx.get(dut.frag.valid)
            w_valid = ctx.get(dut.frame.valid)
            if (jammed is None and not offer and not f_valid and not w_valid
                    and not ctx.get(dut.status.busy)):
                if stop is not None:
                    raise CosimMismatch(unreached_message(label, len(record.fragments),
                                                           stop.fragments))
                return cycle    # every command taken (at an earlier edge) and all done
            frag_raw = frags.take(ctx, f_valid, label, cycle, refuse=jammed is not None)
            word_raw = words.take(ctx, w_valid, label, cycle)
            if frag_raw is not None:
                record.fragments.append(unpack(frag_shape, frag_raw))
                record.frag_cycles.append(cycle)
                last = cycle
                if stop is not None and len(record.fragments) == stop.fragments:
                    jammed = cycle
            if word_raw is not None:
                record.frames.append(unpack(frame_shape, word_raw))
                record.frame_cycles.append(cycle)
                last = cycle
            if ctx.get(vertex_out.valid) and ctx.get(vertex_out.ready):
                record.phong.append(bool(ctx.get(vertex_out.payload.phong)))
            if offer and ctx.get(dut.cmd.ready):
                record.cmd_cycles.append(cycle)
                sent += 1
                last = cycle
            await ctx.tick()
            cycle += 1
            if bar is not None and cycle % 256 == 0:
                bar.update(done + len(record.fragments) + sent)

    async def bench(ctx):
        # hold reset low: the module starts idle
        if reset is not None:
            first_limit = None if max_cycles is None else max_cycles + reset.jam
            await drive(ctx, commands, ShaderRun(), first_limit, f"{name} (before the reset)",
                        reset, 0)
            ctx.set(dut.cmd.valid, 0)
            ctx.set(rst, 1)
            await ctx.tick()    # one cycle, the strictest: a longer reset
            ctx.set(rst, 0)     # lets stale state drain from reset inputs
            if ctx.get(dut.status.busy):
                raise CosimMismatch(f"{name}: still busy right after the reset")
        run.cycles = await drive(ctx, after, run, max_cycles, name, done=before)
        run.status = unpack(dut.status.shape(), ctx.get(Value.cast(dut.status)))

    top = dut if reset is None else ResetInserter(rst)(dut)
    # elaborated to check its invariants on every cycle (CheckInvariants)
    sim = Simulator(Fragment.get(top, CheckInvariants()))
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    try:
        with maybe_vcd(sim, name, vcd):
            start = time.perf_counter()
            sim.run()
            run.seconds = time.perf_counter() - start
    finally:
        if bar is not None:
            bar.close()
    return run


def polygon_report(commands, run, modes_taken, *, interval=2):
    """Per polygon: its chosen mode, pixels (fragments), setup cycles and
    cycles.

    ``cycles`` runs from the previous polygon's last fragment (for the first,
    from its command taken) to its own last fragment, so the polygons'
    cycles add up to the run's. ``setup_cycles`` is the part of that before
    its first fragment that the pixel stage could not hide: the gap after the
    previous polygon's last fragment beyond the pixel interval (for the first
    polygon, its whole latency from command to first fragment). 0 means the
    polygon's set-up was entirely overlapped with the previous one's pixels.
    ``modes_taken`` is the mode each polygon was shaded in.
    """
    tri_cycles = [c for cmd, c in zip(commands, run.cmd_cycles) if cmd["op"] == 1]
    first, last, count = {}, {}, {}
    for frag, cycle in zip(run.fragments, run.frag_cycles):
        p = frag["poly"]
        first.setdefault(p, cycle)
        last[p] = cycle
        count[p] = count.get(p, 0) + 1
    rows = []
    previous_end = None
    for p, taken in enumerate(tri_cycles):
        key = p & 0xFFFF
        start = taken if previous_end is None else previous_end
        if key in first:
            exposed = first[key] - taken if previous_end is None else \
                max(0, first[key] - previous_end - interval)
            cycles = last[key] - start
            previous_end = last[key]
        else:
            exposed, cycles = None, 0
        rows.append({"id": p, "mode": modes_taken[p], "pixels": count.get(key, 0),
                     "setup_cycles": exposed, "cycles": cycles})
    return rows
