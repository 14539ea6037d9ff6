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
from .driver import STOP, Source, drive
from .harness import pack, unpack, CosimMismatch, HeldOutput, maybe_vcd
from .runs import (Progress, ResetPoint, ShaderHang, ShaderRun, Xorshift, hang_message,
                   hang_window, threshold16, unreached_message)


__all__ = ["run_shader"]


class _StalledOutput:
    """An output stream taken with random stalls: ``ready`` drawn each cycle
    from the output's own :class:`Xorshift` stream (and held low while
    ``refuse()``), a refused payload checked to stay offered as it was, a
    payload taken handed to ``on_take(raw, cycle)``."""

    def __init__(self, port, rng, stall16, what):
        self.port, self.rng, self.stall16 = port, rng, stall16
        self.payload = Value.cast(port.payload)
        self.ready = None        # as last set: set again only when it changes
        self.output = HeldOutput(what)
        self.label, self.on_take, self.refuse = None, None, lambda: False

    def start(self, label, on_take, refuse=None):
        """A part of the run begins: what is refused before it is dropped."""
        self.output.held = None
        self.label, self.on_take = label, on_take
        self.refuse = refuse or (lambda: False)

    def take(self, ctx, cycle):
        ready = self.rng.draw16() >= self.stall16 and not self.refuse()
        if ready != self.ready:
            ctx.set(self.port.ready, ready)
            self.ready = ready
        valid = ctx.get(self.port.valid)
        raw = self.output.take(valid, ctx.get(self.payload) if valid else None, ready,
                               self.label, cycle)
        if raw is None:
            return False
        self.on_take(raw, cycle)
        return True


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

    async def run_part(self, ctx, cmds, record, limit, label, stop=None, done=0):
        """One part of the run: offer ``cmds`` and note what comes out in
        ``record`` until the module is idle, or (``stop``, a ResetPoint) until
        that point has passed; return the cycles it took. ``limit`` is the
        part's max_cycles (or None), ``done`` what the progress bar counts
        from."""
        dut = self.dut
        source = Source(dut.cmd.valid, dut.cmd.ready,
                        lambda ctx, raw: ctx.set(self.cmd_payload, raw),
                        [pack(self.cmd_shape, c) for c in cmds])
        record.cmd_cycles = source.cycles
        # the cycle the reset point's last fragment was taken (-1: at the start)
        jammed = -1 if stop is not None and stop.fragments == 0 else None

        def on_fragment(raw, cycle):
            nonlocal jammed
            record.fragments.append(unpack(self.frag_shape, raw))
            record.frag_cycles.append(cycle)
            if stop is not None and len(record.fragments) == stop.fragments:
                jammed = cycle

        def on_word(raw, cycle):
            record.frames.append(unpack(self.frame_shape, raw))
            record.frame_cycles.append(cycle)
        self.frags.start(label, on_fragment, refuse=lambda: jammed is not None)
        self.words.start(label, on_word)

        def stuck(reason, cycle, last):
            return ShaderHang(hang_message(
                label, reason, cycle=cycle, sent=source.sent, total=len(source.items),
                fragments=len(record.fragments), words=len(record.frames), last=last))

        def guard(cycle, last):
            if limit is not None and cycle >= limit:
                raise stuck(f"max_cycles ({limit}) reached", cycle, last)
            if jammed is None and cycle - last > self.window:
                raise stuck(f"stuck (nothing taken for {self.window} cycles)", cycle, last)
            if jammed is not None and cycle - jammed > stop.jam:
                return STOP

        def idle(ctx, offer):
            # every command taken (at an earlier edge) and all done
            if (jammed is not None or offer or ctx.get(dut.frag.valid)
                    or ctx.get(dut.frame.valid) or ctx.get(dut.status.busy)):
                return False
            if stop is not None:
                raise CosimMismatch(unreached_message(label, len(record.fragments),
                                                       stop.fragments))
            return True

        def watch(ctx, cycle):
            out = self.vertex_out
            if ctx.get(out.valid) and ctx.get(out.ready):
                record.phong.append(bool(ctx.get(out.payload.phong)))

        def after(cycle):
            if self.bar is not None and cycle % 256 == 0:
                self.bar.update(done + len(record.fragments) + source.sent)
        return await drive(ctx, source, [self.frags, self.words], guard=guard, idle=idle,
                           watch=watch, after=after)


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
            await driver.run_part(ctx, commands, ShaderRun(), first_limit,
                                  f"{name} (before the reset)", reset, 0)
            ctx.set(dut.cmd.valid, 0)
            ctx.set(rst, 1)
            await ctx.tick()    # one cycle, the strictest: a longer reset
            ctx.set(rst, 0)     # lets stale state drain from reset inputs
            if ctx.get(dut.status.busy):
                raise CosimMismatch(f"{name}: still busy right after the reset")
        run.cycles = await driver.run_part(ctx, after, run, max_cycles, name, done=before)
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
