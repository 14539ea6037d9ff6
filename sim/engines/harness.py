"""Stream drivers for the Amaranth simulator, shared by every test and command.

:func:`run_stream` feeds a list of payloads into a unit's ``i`` stream, with
random gaps on ``i.valid`` and random stalls on ``o.ready``, collects every
``o`` payload, and checks the stream rule on the way: while ``o.valid`` is
high and ``o.ready`` low, the next cycle still shows ``o.valid`` and the same
payload. :func:`compare` reports the first mismatch with its input and cycle.

A run has no length fixed in advance: it fails when nothing has been taken
(no input, no output) for :func:`stream_hang_window` cycles -- the unit's
latency and a margin, plus the longest run of refusals that random stalls
and gaps make but with a chance of 2^-40 -- or at an optional absolute
``max_cycles``. The shading module's engines (:mod:`hshade.sim.engines.shader_sim`)
use the same discipline and :func:`refusal_cycles`.

Payloads are plain integers, or dicts of integers for struct layouts.
Set ``HSHADE_VCD=DIR`` to write a waveform of every run into ``DIR``.
"""

import contextlib
import math
import os
import random
from dataclasses import dataclass, field

from amaranth.hdl import Fragment, Value
from amaranth.sim import Simulator

from ...hdl.pipeline import CheckInvariants
from ..host.payloads import pack, unpack, unpacker
from .driver import STOP, Source, drive


__all__ = ["pack", "unpack", "unpacker", "HeldOutput", "StreamRun", "run_stream", "compare",
           "field_differences", "CosimMismatch",
           "records", "cosim", "send", "receive", "maybe_vcd", "REFUSAL_BITS",
           "refusal_cycles", "HANG_MARGIN", "stream_hang_window"]


class HeldOutput:
    """The AXI4-Stream rule on an output taken with stalls, for every
    testbench: a payload refused (offered while ``ready`` was low) must be
    offered again, unchanged, on the next cycle."""

    def __init__(self, what):
        self.what = what
        self.held = None         # the payload refused on the last cycle

    def take(self, valid, payload, ready, label, cycle):
        """This cycle's output, ``payload`` (read while ``valid``): the one
        taken (``ready``), or None; a refused one that changed or left is a
        :class:`CosimMismatch` naming the cycle."""
        if self.held is not None and (not valid or payload != self.held):
            now = payload if valid else "no valid"
            raise CosimMismatch(f"{label}: cycle {cycle}: a refused {self.what} changed "
                                f"({self.held!r} -> {now!r})")
        self.held = None
        if not valid:
            return None
        if ready:
            return payload
        self.held = payload
        return None


@dataclass
class StreamRun:
    """What a run of :func:`run_stream` saw."""
    outputs: list = field(default_factory=list)
    in_cycles: list = field(default_factory=list)     # cycle each input was taken
    out_cycles: list = field(default_factory=list)    # cycle each output was taken
    cycles: int = 0
    finish: object = None                             # what ``finish(ctx)`` returned

    @property
    def latencies(self):
        return [o - i for i, o in zip(self.in_cycles, self.out_cycles)]


class CosimMismatch(AssertionError):
    pass


#: A refusal run (a stalled output, a source's gap) is longer than a hang
#: window allows with a probability of at most 2^-REFUSAL_BITS.
REFUSAL_BITS = 40


def refusal_cycles(stall16):
    """How long an offered output may be refused in a row, with ``ready``
    low with probability ``stall16 / 65536`` on each cycle: longer happens
    with a probability of at most 2^-REFUSAL_BITS. At 65536 (never ready)
    waiting cannot help, and the answer is 1."""
    if stall16 <= 0:
        return 0
    if stall16 >= 65536:
        return 1
    return math.ceil(REFUSAL_BITS / -math.log2(stall16 / 65536))


def _threshold16(probability):
    """``probability`` as a 16-bit threshold, rounded up, so that the
    refusal run it gives is never too short for the probability itself."""
    return min(65536, math.ceil(probability * 65536))


#: Cycles a unit may work beyond its latency without taking an input or
#: having an output taken: the work between items that a latency does not
#: count (the vertex stage's light passes, the rasterizer's walk down a
#: triangle's rows, a cycle a row, up to 1024, with no pixel to emit). A
#: run that can be quiet for longer -- several such triangles queued
#: behind the last input -- passes a larger ``margin``.
HANG_MARGIN = 2000


def stream_hang_window(latency=0, *, stall=0.0, gap=0.0, ready_every=None, margin=HANG_MARGIN):
    """The cycles without progress (nothing taken on either stream) after
    which a run of :func:`run_stream` or :func:`receive` is stuck.

    Between two takes a unit waits for an input, at most a run of the
    source's gaps, or works on what it holds, at most its ``latency`` and
    the ``margin``, and then offers an output, which the sink refuses at
    most a run of stalls (``ready_every=n``: ``n`` cycles). The probability
    that either run is longer is bounded by :func:`refusal_cycles`."""
    refusals = refusal_cycles(_threshold16(stall)) if ready_every is None else ready_every
    return latency + margin + refusals + refusal_cycles(_threshold16(gap))


def _hang_message(name, what, *, cycle, sent, total, received, wanted, last):
    """The message of a stuck :func:`run_stream` or :func:`receive` run."""
    since = "the start" if last < 0 else f"cycle {last}"
    sent_part = "" if sent is None else f"{sent} of {total} items sent, "
    return (f"{name}: {what} at cycle {cycle}: {sent_part}{received} of {wanted} received; "
            f"last progress at {since}")


def _stuck_reason(cycle, last, window, max_cycles):
    """Why a run stops at ``cycle`` (None: it goes on): nothing taken since
    ``last`` for more than ``window`` cycles, or ``max_cycles`` reached."""
    if max_cycles is not None and cycle >= max_cycles:
        return f"max_cycles ({max_cycles}) reached"
    if cycle - last > window:
        return f"stuck (nothing taken for {window} cycles)"
    return None


@contextlib.contextmanager
def maybe_vcd(sim, name, vcd):
    """Around ``sim.run()``: write a waveform to ``vcd`` if given, else to
    ``$HSHADE_VCD/<name>.vcd`` if that variable is set, else none."""
    if vcd is None and os.environ.get("HSHADE_VCD"):
        os.makedirs(os.environ["HSHADE_VCD"], exist_ok=True)
        vcd = os.path.join(os.environ["HSHADE_VCD"], f"{name}.vcd")
    if vcd:
        with sim.write_vcd(vcd):
            yield
    else:
        yield


def _check_progress(name, cycle, last, done, window, max_cycles, **counts):
    """Raise a CosimMismatch if nothing was taken for ``window`` cycles
    (before the end: ``done`` is False) or at ``max_cycles``."""
    reason = _stuck_reason(cycle, cycle if done else last, window, max_cycles)
    if reason is not None:
        raise CosimMismatch(_hang_message(name, reason, cycle=cycle, last=last, **counts))


class _StreamSink:
    """A unit's output ``o``, taken with random stalls (``stall``, drawn from
    ``rng``) or one cycle in ``ready_every``, into ``run``."""

    def __init__(self, dut, run, name, rng, stall, ready_every):
        self.dut, self.run, self.name = dut, run, name
        self.rng, self.stall, self.ready_every = rng, stall, ready_every
        self.payload, self.shape = Value.cast(dut.o.payload), dut.o.payload.shape()
        self.output = HeldOutput("output")

    def take(self, ctx, cycle):
        every = self.ready_every
        ready = self.rng.random() >= self.stall if every is None else cycle % every == every - 1
        ctx.set(self.dut.o.ready, ready)
        valid = ctx.get(self.dut.o.valid)
        raw = self.output.take(valid, ctx.get(self.payload) if valid else None, ready,
                               self.name, cycle)
        if raw is None:
            return False
        self.run.outputs.append(unpack(self.shape, raw))
        self.run.out_cycles.append(cycle)
        return True


def run_stream(dut, items, *, gap=0.0, stall=0.0, seed=0, max_cycles=None,
               name="run", vcd=None, setup=None, n_outputs=None, extra_cycles=0,
               ready_every=None, finish=None, monitor=None, margin=HANG_MARGIN):
    """Drive ``items`` through ``dut.i`` and collect ``dut.o``.

    ``gap`` is the probability that the source holds ``i.valid`` low in a
    cycle, ``stall`` the probability that the sink holds ``o.ready`` low.
    ``setup(ctx)``, if given, is awaited once before the first item (for
    configuration ports). The run ends when ``n_outputs`` items (default: one
    per input) have come out, then goes on ``extra_cycles`` more, collecting
    anything further (so that a unit that emits too much is caught). Fails
    with :class:`CosimMismatch` when nothing has been taken for
    :func:`stream_hang_window` cycles (``dut.latency``, if it has one, plus
    ``margin`` and the refusal runs of ``stall`` and ``gap``), or at
    ``max_cycles`` (None: no limit), naming the cycle, the items sent and
    received and the last cycle anything was taken.

    ``ready_every=n`` replaces the random stalls by a consumer that takes one
    item every ``n`` cycles (``o.ready`` high one cycle in ``n``), e.g. the
    light unit. ``finish(ctx)``, if given, is awaited once after the run (for
    read-out ports); what it returns is the run's ``finish``.
    ``monitor(ctx, cycle)``, if given, is called on every cycle, after the
    inputs are set (to check invariants of the unit's internals).
    """
    rng = random.Random(seed)
    in_shape = dut.i.payload.shape()
    raws = [pack(in_shape, item) for item in items]
    n_outputs = len(raws) if n_outputs is None else n_outputs
    window = stream_hang_window(getattr(dut, "latency", 0), stall=stall, gap=gap,
                                ready_every=ready_every, margin=margin)
    run = StreamRun()
    i_payload = Value.cast(dut.i.payload)

    async def bench(ctx):
        if setup is not None:
            await setup(ctx)
        source = Source(dut.i.valid, dut.i.ready, lambda ctx, raw: ctx.set(i_payload, raw), raws,
                        gap=lambda: rng.random() < gap)
        run.in_cycles = source.cycles
        sink = _StreamSink(dut, run, name, rng, stall, ready_every)
        done_at = None

        def guard(cycle, last):
            if done_at is not None and cycle >= done_at + extra_cycles:
                return STOP
            # after the end, the extra cycles only watch for surplus outputs
            _check_progress(name, cycle, last, done_at is not None, window, max_cycles,
                            sent=source.sent, total=len(raws), received=len(run.outputs),
                            wanted=n_outputs)

        def after(cycle):
            nonlocal done_at
            if done_at is None and len(run.outputs) >= n_outputs and source.done:
                done_at = run.cycles = cycle
        await drive(ctx, source, [sink], guard=guard, watch=monitor, after=after)
        if finish is not None:
            run.finish = await finish(ctx)

    # elaborated to check its invariants on every cycle (CheckInvariants)
    sim = Simulator(Fragment.get(dut, CheckInvariants()))
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    with maybe_vcd(sim, name, vcd):
        sim.run()
    return run


async def send(ctx, port, payload, *, max_cycles=10_000, name="send"):
    """In a testbench: offer one ``payload`` on a unit's input stream
    ``port`` (a command port, say) until it is taken."""
    ctx.set(Value.cast(port.payload), pack(port.payload.shape(), payload))
    ctx.set(port.valid, 1)
    for _ in range(max_cycles):
        ready = ctx.get(port.ready)
        await ctx.tick()
        if ready:
            ctx.set(port.valid, 0)
            return
    raise CosimMismatch(f"{name}: not taken in {max_cycles} cycles")


async def receive(ctx, port, count, *, stall=0.0, seed=0, max_cycles=None, name="receive",
                  latency=0, margin=HANG_MARGIN):
    """In a testbench: take ``count`` items from a unit's output stream
    ``port`` (a read-out port, say), holding ``ready`` low with probability
    ``stall``, checking the stream rule as :func:`run_stream` does. Returns
    the items, unpacked.

    Fails as :func:`run_stream` does: nothing taken for
    :func:`stream_hang_window` cycles (``latency``, the cycles before the
    first item may be offered, plus ``margin`` and the stall's refusal
    run), or at ``max_cycles`` (None: no limit)."""
    rng = random.Random(seed)
    shape = port.payload.shape()
    payload = Value.cast(port.payload)
    window = stream_hang_window(latency, stall=stall, margin=margin)
    items, output = [], HeldOutput("output")
    cycle, last = 0, -1
    while True:
        if len(items) == count:
            ctx.set(port.ready, 0)
            return items
        _check_progress(name, cycle, last, False, window, max_cycles, sent=None, total=None,
                        received=len(items), wanted=count)
        ready = rng.random() >= stall
        ctx.set(port.ready, ready)
        valid = ctx.get(port.valid)
        raw = output.take(valid, ctx.get(payload) if valid else None, ready, name, cycle)
        if raw is not None:
            items.append(unpack(shape, raw))
            last = cycle
        await ctx.tick()
        cycle += 1


def field_differences(want, have, path=""):
    """``(path, want, have)`` of each leaf field where two payloads (nested
    dicts and lists, as :func:`unpack` returns them) differ, e.g.
    ``("chan[1].dy", 5, 6)``; a field missing from ``have`` is None."""
    if isinstance(want, dict):
        for key, value in want.items():
            yield from field_differences(value, have.get(key) if isinstance(have, dict) else None,
                                         f"{path}.{key}" if path else key)
    elif isinstance(want, list):
        for k, value in enumerate(want):
            yield from field_differences(
                value, have[k] if isinstance(have, list) and k < len(have) else None,
                f"{path}[{k}]")
    elif want != have:
        yield path, want, have


def _differing_fields(want, have, part_of, most=4):
    """The first ``most`` differing fields as text, each with the part that
    makes it when ``part_of(path)`` names one."""
    rows = []
    for path, w, h in field_differences(want, have):
        part = part_of(path) if part_of is not None else None
        rows.append(f"{path or 'payload'}: RTL {h!r}, model {w!r}"
                    + (f" (made by {part})" if part else ""))
    more = f"; and {len(rows) - most} more" if len(rows) > most else ""
    return "; ".join(rows[:most]) + more


def compare(name, inputs, expected, run, *, describe=None, part_of=None):
    """Raise :class:`CosimMismatch` at the first output that differs from
    ``expected``, naming its input, the cycle it left the unit and the
    fields that differ (with ``part_of(path)``, the part of the unit that
    makes each, e.g. :func:`hshade.hdl.raster.record_part`).

    For a unit with one output per input the input is ``inputs[k]``;
    otherwise pass ``describe(k)``, which names what output ``k`` came from.
    """
    got = run.outputs
    for k, (want, have) in enumerate(zip(expected, got)):
        if want != have:
            if describe is not None:
                source = describe(k)
            elif len(inputs) == len(expected):
                source = f"input {inputs[k]!r}, taken at cycle {run.in_cycles[k]}"
            else:
                source = f"output {k}"
            raise CosimMismatch(
                f"{name}: item {k} ({source}) at cycle {run.out_cycles[k]}: "
                f"{_differing_fields(want, have, part_of)}; RTL gave {have!r}, model gives "
                f"{want!r}")
    if len(got) != len(expected):
        raise CosimMismatch(f"{name}: RTL gave {len(got)} items, model {len(expected)}")


def records(**columns):
    """Columns of equal length (arrays or lists) to a list of dicts of ints,
    the payload form that :func:`run_stream` takes and returns."""
    names = list(columns)
    return [dict(zip(names, map(int, row))) for row in zip(*columns.values())]


def cosim(dut, inputs, expected, *, name, gap=0.25, stall=0.25, seed=0, **kwargs):
    """Run ``inputs`` through ``dut`` with random gaps and stalls and check the
    outputs against ``expected``, item by item. Returns the run. Other keyword
    arguments go to :func:`run_stream`."""
    describe, part_of = kwargs.pop("describe", None), kwargs.pop("part_of", None)
    run = run_stream(dut, inputs, gap=gap, stall=stall, seed=seed, name=name, **kwargs)
    compare(name, inputs, expected, run, describe=describe, part_of=part_of)
    return run
