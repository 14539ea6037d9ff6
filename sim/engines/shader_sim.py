"""Drive the shading module in the Amaranth simulator.

:func:`run_shader` feeds a command stream into ``cmd`` (each command offered
until the module takes it), takes ``frag`` and ``frame`` with random stalls
(``frag.ready`` low with probability ``stall``, ``frame.ready`` with
``frame_stall``, each from its own :class:`Xorshift` stream of the seed),
checks that a refused output keeps its payload, and records when each
command was taken and each fragment and frame word left, for the
per-polygon cycle report (:func:`~.runs.polygon_report`). The Verilator engine
(:mod:`hshade.sim.engines.verilator_shader`) does the same cycle for cycle, so the
two engines' runs compare exactly.

A run has no fixed length: it fails (:class:`~.runs.ShaderHang`) when
nothing has been taken -- no command, no fragment, no frame word -- for
:func:`~.runs.hang_window` cycles, or when it reaches an optional
``max_cycles``. A :class:`~.runs.ResetPoint` resets the module in the
middle of a run.
"""

import time

from amaranth.hdl import Fragment, ResetInserter, Signal, Value
from amaranth.sim import Simulator

from ...hdl.pipeline import CheckInvariants
from ..host.words import commands_of
from .harness import pack, unpack, CosimMismatch, maybe_vcd
from .runs import (Progress, ResetPoint, ShaderHang, ShaderRun, Xorshift, hang_message,
                   hang_window, threshold16, unreached_message)


__all__ = ["run_shader"]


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


class _ShaderDriver:
    """The testbench of one run: the command stream offered, both outputs
    taken with their stalls, the vertex stage's Phong decisions watched."""

    def __init__(self, dut, *, seed, stall16, frame_stall16, window, bar):
        self.dut, self.window, self.bar = dut, window, bar
        self.frags = _StalledOutput(dut.frag, Xorshift(seed), stall16, "fragment")
        self.words = _StalledOutput(dut.frame, Xorshift(seed, "frame"), frame_stall16,
                                    "frame word")
        self.cmd_shape = dut.cmd.payload.shape()
        self.frag_shape = dut.frag.payload.shape()
        self.frame_shape = dut.frame.payload.shape()
        self.cmd_payload = Value.cast(dut.cmd.payload)
        self.vertex_out = dut.vertex.o      # watched for the per-polygon Phong decision

    async def drive(self, ctx, cmds, record, limit, label, stop=None, done=0):
        """One part of the run: offer ``cmds`` and note what comes out in
        ``record`` until the module is idle, or (``stop``, a ResetPoint) until
        that point has passed; return the cycles it took. ``limit`` is the
        part's max_cycles (or None), ``done`` what the progress bar counts
        from."""
        dut, frags, words, window, bar = self.dut, self.frags, self.words, self.window, self.bar
        cmd_shape, frag_shape, frame_shape = self.cmd_shape, self.frag_shape, self.frame_shape
        cmd_payload, vertex_out = self.cmd_payload, self.vertex_out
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


def run_shader(dut, commands, *, stall=0.0, frame_stall=0.0, seed=0, n_fragments=None,
               max_cycles=None, name="shader", vcd=None, progress=None, reset=None):
    """Run ``commands`` (payloads, or the words of
    :func:`~hshade.sim.host.words.to_words`) through ``dut`` (a ShadingModule).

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
    stall16, frame_stall16 = threshold16("stall", stall), threshold16("frame_stall", frame_stall)
    if reset is not None and not isinstance(reset, ResetPoint):
        raise TypeError(f"reset must be a ResetPoint or None, not {reset!r}")
    commands = commands_of(commands, subpixel_bits=dut.subpixel_bits)
    window = hang_window(dut.width, dut.height, stall16=stall16, frame_stall16=frame_stall16,
                         vertex_fifo=dut.vertex.fifo_depth, normalize=dut.normalize)
    expected = n_fragments if n_fragments is not None else 0
    after = commands if reset is None else reset.commands    # the part the run reports
    before = 0 if reset is None else reset.fragments + len(commands)     # for the progress bar
    run = ShaderRun()
    bar = Progress(before + expected + len(after), f"{name}") if progress else None
    driver = _ShaderDriver(dut, seed=seed, stall16=stall16, frame_stall16=frame_stall16,
                           window=window, bar=bar)
    rst = Signal()

    async def bench(ctx):
        # hold reset low: the module starts idle
        if reset is not None:
            first_limit = None if max_cycles is None else max_cycles + reset.jam
            await driver.drive(ctx, commands, ShaderRun(), first_limit, f"{name} (before the reset)",
                        reset, 0)
            ctx.set(dut.cmd.valid, 0)
            ctx.set(rst, 1)
            await ctx.tick()    # one cycle, the strictest: a longer reset
            ctx.set(rst, 0)     # lets stale state drain from reset inputs
            if ctx.get(dut.status.busy):
                raise CosimMismatch(f"{name}: still busy right after the reset")
        run.cycles = await driver.drive(ctx, after, run, max_cycles, name, done=before)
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
