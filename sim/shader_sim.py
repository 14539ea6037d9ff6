"""Drive the shading module in the Amaranth simulator.

:func:`run_shader` feeds a command stream into ``cmd`` (as fast as the
module takes it), takes ``frag`` with random stalls and ``frame`` always,
and records when each command was taken and each fragment left, for the
per-polygon cycle report (:func:`polygon_report`).
"""

import sys
import time
from dataclasses import dataclass, field

from amaranth.hdl import ResetInserter, Signal, Value
from amaranth.sim import Simulator

from .harness import pack, unpack, CosimMismatch, _maybe_vcd


__all__ = ["ShaderRun", "ResetPoint", "Xorshift", "run_shader", "polygon_report", "Progress"]


@dataclass
class ShaderRun:
    fragments: list = field(default_factory=list)
    frag_cycles: list = field(default_factory=list)
    frames: list = field(default_factory=list)
    cmd_cycles: list = field(default_factory=list)    # cycle each command was taken
    cycles: int = 0                                  # until the module was idle again
    status: dict = None
    phong: list = field(default_factory=list)        # per polygon: the vertex stage's decision
    seconds: float = 0.0                             # wall time of the simulation itself


class Xorshift:
    """The stall generator of the C++ drivers (xorshift64*, 16-bit draws), so
    that the Amaranth simulator and Verilator stall on the same cycles and
    their cycle counts can be compared exactly."""
    MASK = (1 << 64) - 1

    def __init__(self, seed):
        self.state = (seed * 2 + 1) & self.MASK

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


def run_shader(dut, commands, *, stall=0.0, seed=0, n_fragments=None, max_cycles=None,
               name="shader", vcd=None, progress=None, reset=None):
    """Run ``commands`` through ``dut`` (a ShadingModule).

    The run ends when every command has been taken and the module is idle
    (``status.busy`` low, no fragment or frame word pending); ``n_fragments``
    (if given) is only used for the progress bar and the timeout, which is
    ``max_cycles`` (default: generous, from the command and fragment counts).

    With ``reset`` (a :class:`ResetPoint`), ``dut`` gets a reset input and
    ``commands`` run only until ``reset.fragments`` fragments have been
    taken and ``reset.jam`` more cycles with ``frag.ready`` low have passed
    (the stalls before are the same ``stall``/``seed`` stream as the rest of
    the run); then ``cmd.valid`` drops, the module is reset for exactly one
    cycle, must be idle right after, and ``reset.commands`` run from the
    start as an ordinary run. The returned :class:`ShaderRun` then reports
    only what happens after the reset: its fragments, frame words, commands
    and Phong decisions, with cycles counted from the first cycle after the
    reset; ``n_fragments`` is that part's count, and ``max_cycles`` bounds
    each part (the first, plus the jam). If ``commands`` are done before the
    reset point, that is a :class:`CosimMismatch`.
    """
    rng = Xorshift(seed)
    stall16 = int(stall * 65536)
    cmd_shape = dut.cmd.payload.shape()
    frag_shape = dut.frag.payload.shape()
    frame_shape = dut.frame.payload.shape()
    expected = n_fragments if n_fragments is not None else 0

    def limit(cmds, fragments):
        if max_cycles is not None:
            return max_cycles
        frame_words = sum(dut.width * dut.height for c in cmds if c["op"] == 3)
        return int((2000 + 64 * len(cmds) + 4 * fragments + 2 * frame_words
                    + 2 * dut.width * dut.height) / max(0.05, 1 - stall))

    after = commands if reset is None else reset.commands    # the part the run reports
    before = 0 if reset is None else reset.fragments + len(commands)     # for the progress bar
    run = ShaderRun()
    cmd_payload = Value.cast(dut.cmd.payload)
    frag_payload = Value.cast(dut.frag.payload)
    frame_payload = Value.cast(dut.frame.payload)
    bar = Progress(before + expected + len(after), f"{name}") if progress else None
    vertex_out = dut.vertex.o      # watched for the per-polygon Phong decision
    rst = Signal()

    async def drive(ctx, cmds, record, timeout, label, stop=None, done=0):
        """One part of the run: offer ``cmds`` and note what comes out in
        ``record`` until the module is idle, or (``stop``, a ResetPoint) until
        that point has passed; return the cycles it took. ``done`` is what the
        progress bar counts from."""
        raws = [pack(cmd_shape, c) for c in cmds]
        sent = 0
        cycle = 0
        held = None
        # the cycle the reset point's last fragment was taken (-1: at the start)
        jammed = -1 if stop is not None and stop.fragments == 0 else None
        while True:
            if cycle >= timeout:
                raise CosimMismatch(f"{label}: timeout after {cycle} cycles with {sent} of "
                                    f"{len(raws)} commands in, "
                                    f"{len(record.fragments)} fragments out")
            if jammed is not None and cycle - jammed > stop.jam:
                return cycle
            offer = sent < len(raws)
            ctx.set(dut.cmd.valid, offer)
            if offer:
                ctx.set(cmd_payload, raws[sent])
            f_valid = ctx.get(dut.frag.valid)
            if (jammed is None and not offer and not f_valid and not ctx.get(dut.status.busy)
                    and not ctx.get(dut.frame.valid)):
                if stop is not None:
                    raise CosimMismatch(f"{label}: idle after {len(record.fragments)} "
                                        f"fragments, so the reset point ({stop.fragments} "
                                        f"fragments) was never reached")
                return cycle    # every command taken (at an earlier edge) and all done
            ready = rng.draw16() >= stall16 and jammed is None
            ctx.set(dut.frag.ready, ready)
            if held is not None and (not f_valid or ctx.get(frag_payload) != held):
                raise CosimMismatch(f"{label}: cycle {cycle}: a stalled fragment changed")
            held = None
            if f_valid:
                raw = ctx.get(frag_payload)
                if ready:
                    record.fragments.append(unpack(frag_shape, raw))
                    record.frag_cycles.append(cycle)
                    if stop is not None and len(record.fragments) == stop.fragments:
                        jammed = cycle
                else:
                    held = raw
            if ctx.get(dut.frame.valid):
                record.frames.append(unpack(frame_shape, ctx.get(frame_payload)))
            if ctx.get(vertex_out.valid) and ctx.get(vertex_out.ready):
                record.phong.append(bool(ctx.get(vertex_out.payload.phong)))
            if offer and ctx.get(dut.cmd.ready):
                record.cmd_cycles.append(cycle)
                sent += 1
            await ctx.tick()
            cycle += 1
            if bar is not None and cycle % 256 == 0:
                bar.update(done + len(record.fragments) + sent)

    async def bench(ctx):
        # hold reset low: the module starts idle
        ctx.set(dut.frame.ready, 1)
        if reset is not None:
            await drive(ctx, commands, ShaderRun(), limit(commands, reset.fragments) + reset.jam,
                        f"{name} (before the reset)", reset, 0)
            ctx.set(dut.cmd.valid, 0)
            ctx.set(rst, 1)
            await ctx.tick()    # one cycle, the strictest: a longer reset
            ctx.set(rst, 0)     # lets stale state drain from reset inputs
            if ctx.get(dut.status.busy):
                raise CosimMismatch(f"{name}: still busy right after the reset")
        run.cycles = await drive(ctx, after, run, limit(after, expected), name, done=before)
        run.status = unpack(dut.status.shape(), ctx.get(Value.cast(dut.status)))

    sim = Simulator(dut if reset is None else ResetInserter(rst)(dut))
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    try:
        with _maybe_vcd(sim, name, vcd):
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
