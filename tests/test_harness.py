"""The stimulus and result plumbing: the compiled unpacker the Verilator
engine uses gives what :func:`unpack` gives, on the layouts it reads
(structs, arrays, signed fields, a union); run_stream and receive fail a
stuck run after their hang window, with a message naming where it stopped,
and not a correct run under a heavy stall; the AXI4-Stream rule every
testbench checks on a stalled output (:class:`HeldOutput`)."""

import random

import pytest
from amaranth.hdl import Module
from amaranth.lib import stream, wiring
from amaranth.lib.wiring import Out
from amaranth.sim import Simulator

from hshade.formats import DepthConfig
from hshade.hdl.depth import frame_layout
from hshade.hdl.shader import COMMAND_LAYOUT, STATUS_LAYOUT, fragment_out_layout
from hshade.hdl.skid import SkidBuffer
from hshade.sim.engines.harness import (HANG_MARGIN, REFUSAL_BITS, CosimMismatch, HeldOutput,
                                       pack, receive, run_stream, stream_hang_window, unpack,
                                       unpacker)


@pytest.mark.parametrize("shape", [fragment_out_layout(64, 64), frame_layout(DepthConfig()),
                                   STATUS_LAYOUT, COMMAND_LAYOUT], ids=["frag", "frame",
                                                                         "status", "command"])
def test_unpacker_equals_unpack(shape):
    rng = random.Random(shape.size)
    fast = unpacker(shape)
    for raw in [0, (1 << shape.size) - 1] + [rng.getrandbits(shape.size) for _ in range(500)]:
        assert fast(raw) == unpack(shape, raw), hex(raw)


def test_unpack_inverts_pack_on_the_fragment():
    shape = fragment_out_layout(64, 64)
    raw = random.Random(1).getrandbits(shape.size)
    assert pack(shape, unpacker(shape)(raw)) == raw


# -- the hang detector of run_stream and receive ---------------------------

class _Counter(wiring.Component):
    """A source of the numbers 0, 1, 2, ... on ``o``: each offered until it
    is taken, or (``offer=False``) none ever offered."""
    o: Out(stream.Signature(16))

    def __init__(self, *, offer=True):
        self.offer = offer
        super().__init__()

    def elaborate(self, platform):
        m = Module()
        m.d.comb += self.o.valid.eq(self.offer)
        with m.If(self.o.valid & self.o.ready):
            m.d.sync += self.o.payload.eq(self.o.payload + 1)
        return m


def _receive_run(dut, count, **kwargs):
    """Run :func:`receive` on ``dut.o``; returns the items, or raises."""
    got = []

    async def bench(ctx):
        got.extend(await receive(ctx, dut.o, count, **kwargs))

    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.run()
    return got


def _old_run_stream_limit(n, gap, stall):
    """The fixed cycle limit run_stream had: 200 plus 20 per item, divided
    by the chance of a cycle with neither gap nor stall, at least 0.05."""
    return int((200 + 20 * n) / max(0.05, (1 - gap) * (1 - stall)))


@pytest.mark.parametrize("stall,n", [(0.97, 60), (0.999, 20)])
def test_run_stream_heavy_stall_passes(stall, n):
    """A correct run under a heavy stall is not failed: at 0.999 it takes
    longer than the old fixed limit allowed."""
    items = list(range(n))
    run = run_stream(SkidBuffer(shape=16), items, stall=stall, seed=3, name="heavy")
    assert run.outputs == items
    if stall > 0.99:
        assert run.cycles > _old_run_stream_limit(n, 0, stall)


def test_receive_heavy_stall_passes():
    """At a stall of 0.99 receiving 150 items takes longer than the old
    limit, (100 + 2 per item) / 0.05 cycles."""
    got = _receive_run(_Counter(), 150, stall=0.99, seed=4)
    assert got == list(range(150))


def test_run_stream_never_ready_fails_with_the_hang_message():
    dut = SkidBuffer(shape=16)
    window = stream_hang_window(dut.latency, stall=1.0)
    assert window == dut.latency + HANG_MARGIN + 1
    # the skid buffer takes two items (its output and skid registers), at
    # cycles 0 and 1, and then nothing more
    want = (f"skid_stuck: stuck (nothing taken for {window} cycles) at cycle {window + 2}: "
            f"2 of 10 items sent, 0 of 10 received; last progress at cycle 1")
    with pytest.raises(CosimMismatch) as info:
        run_stream(dut, list(range(10)), stall=1.0, name="skid_stuck")
    assert str(info.value) == want


def test_receive_nothing_offered_fails_with_the_hang_message():
    window = stream_hang_window(5, margin=10)
    with pytest.raises(CosimMismatch, match=rf"silent: stuck \(nothing taken for {window} "
                       rf"cycles\) at cycle {window}: 0 of 3 received; last progress at "
                       r"the start"):
        _receive_run(_Counter(offer=False), 3, latency=5, margin=10, name="silent")


def test_max_cycles_is_an_absolute_limit():
    with pytest.raises(CosimMismatch, match=r"max_cycles \(50\) reached at cycle 50: "
                       r"50 of 100 items sent"):
        run_stream(SkidBuffer(shape=16), list(range(100)), max_cycles=50, name="short")


def test_window_covers_the_refusal_runs():
    """The window grows with the stall and the gap so that a refusal run
    longer than it has a chance of at most 2^-REFUSAL_BITS."""
    assert stream_hang_window(0, margin=0) == 0
    for p in (0.5, 63488 / 65536, 65472 / 65536):        # 16-bit thresholds
        run = stream_hang_window(0, stall=p, margin=0)
        assert p ** run <= 2.0 ** -REFUSAL_BITS < p ** (run - 1)
        assert stream_hang_window(0, gap=p, margin=0) == run
    assert stream_hang_window(0, ready_every=4, margin=0) == 4


def test_held_output_takes_and_holds():
    out = HeldOutput("fragment")
    assert out.take(False, None, True, "t", 0) is None          # nothing offered
    assert out.take(True, 5, False, "t", 1) is None             # refused: held
    assert out.take(True, 5, False, "t", 2) is None             # refused again, unchanged
    assert out.take(True, 5, True, "t", 3) == 5                 # taken
    assert out.take(True, 6, True, "t", 4) == 6                 # a new one, taken at once


@pytest.mark.parametrize("valid,payload,message", [
    (True, 8, r"^t: cycle 2: a refused fragment changed \(7 -> 8\)$"),
    (False, None, r"^t: cycle 2: a refused fragment changed \(7 -> 'no valid'\)$"),
])
def test_held_output_refuses_a_change(valid, payload, message):
    out = HeldOutput("fragment")
    assert out.take(True, 7, False, "t", 1) is None
    with pytest.raises(CosimMismatch, match=message):
        out.take(valid, payload, True, "t", 2)
