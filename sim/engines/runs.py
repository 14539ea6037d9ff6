"""What a run of the shading module is, in either engine: its record
(:class:`ShaderRun`), the stall generator both share (:class:`Xorshift`),
when it is stuck (:func:`hang_window`, :class:`ShaderHang`, the messages),
a reset in its middle (:class:`ResetPoint`), its progress bar, and the
per-polygon cycle report of a run (:func:`polygon_report`)."""

import functools
import sys
import time
from dataclasses import dataclass, field

from amaranth.hdl import Fragment

from ...hdl.depth import DepthUnit
from ...hdl.light import LightUnit
from ...hdl.raster import Rasterizer, TriangleSetup
from ...hdl.vertex import MAX_PASSES
from .harness import CosimMismatch, refusal_cycles


__all__ = ["ShaderRun", "ResetPoint", "ShaderHang", "Xorshift", "quiet_cycles", "hang_window",
           "threshold16", "hang_message", "unreached_message", "polygon_report", "Progress"]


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
