"""The board's DVI output: the video timer against the mode's definition
(every cycle of small modes, every change over a VGA frame), the TMDS
encoder against the host's decoder (written separately from the DVI
specification) with its disparity and transition bounds, the shifter's bit
order, the serializer built for the ULX3S, and the decoder on captures of
the simulated encoders: timing, picture, stray periods and its errors."""

import random
import time

import numpy as np
import pytest
from amaranth.hdl import Cat, ClockDomain, Elaboratable, Module
from amaranth.lib import io
from amaranth.sim import Simulator
from amaranth_boards.ulx3s import ULX3S_85F_Platform

from hshade.formats.board import TMDS_CONTROL, VGA_640X480, VideoTiming
from hshade.hdl.board.video import (CLOCK_SYMBOL, TmdsEncoder, TmdsSerializer, TmdsShifter,
                                    VideoTimer)
from hshade.sim.board.tmds import decode_screen, decode_symbols, valid_symbols
from board_bench import simulate
from unbuilt import unbuilt

#: Small modes, to run whole frames: one of each polarity, one with no porches.
SMALL = VideoTiming(h_active=12, h_front=3, h_sync=4, h_back=5,
                    v_active=7, v_front=2, v_sync=3, v_back=2)
SMALL_HIGH = VideoTiming(h_active=9, h_front=1, h_sync=2, h_back=3,
                         v_active=5, v_front=1, v_sync=1, v_back=3, sync_active=1)
NO_PORCHES = VideoTiming(h_active=6, h_front=0, h_sync=3, h_back=0,
                         v_active=4, v_front=0, v_sync=2, v_back=0)

TIMER_OUTPUTS = ("active", "hsync", "vsync", "frame_start", "vblank_start")


def _ones(symbols):
    return np.array([bin(int(s)).count("1") for s in symbols])


def _transitions(symbol):
    return bin((symbol ^ (symbol >> 1)) & 0x1FF).count("1")


def _timer_model(timing, cycles):
    """Every output of the timer on cycles 0.., from the mode's definition."""
    t = np.arange(cycles)
    x, y = t % timing.h_total, (t // timing.h_total) % timing.v_total
    in_h = (x >= timing.h_sync_start) & (x < timing.h_sync_start + timing.h_sync)
    in_v = (y >= timing.v_sync_start) & (y < timing.v_sync_start + timing.v_sync)
    return {"x": x, "y": y, "active": (x < timing.h_active) & (y < timing.v_active),
            "hsync": in_h if timing.sync_active else ~in_h,
            "vsync": in_v if timing.sync_active else ~in_v, "frame_start": (x == 0) & (y == 0),
            "vblank_start": (x == 0) & (y == timing.v_active)}


# -- the timer -----------------------------------------------------------------

@pytest.mark.parametrize("timing", [SMALL, SMALL_HIGH, NO_PORCHES], ids=["low", "high", "no_porches"])
def test_timer_every_cycle(timing):
    """Two frames and a bit of a small mode, every output on every cycle."""
    dut = VideoTimer(timing=timing)
    cycles = 2 * timing.h_total * timing.v_total + 3 * timing.h_total + 2
    names = ("x", "y") + TIMER_OUTPUTS
    seen = {name: [] for name in names}

    async def bench(ctx):
        for _ in range(cycles):
            for name in names:
                seen[name].append(ctx.get(getattr(dut, name)))
            await ctx.tick()

    simulate(dut, bench, "timer_small")
    want = _timer_model(timing, cycles)
    for name in names:
        np.testing.assert_equal(np.array(seen[name]), want[name].astype(int), err_msg=name)


def test_timer_vga_frame():
    """A whole VGA frame and three lines: the outputs at every change, with
    the pixel it happens on, against the mode (the VESA 640x480 positions:
    hsync low on pixels 656..751, vsync low on lines 490, 491)."""
    dut = VideoTimer(timing=VGA_640X480)
    frame = VGA_640X480.h_total * VGA_640X480.v_total
    cycles = frame + 3 * VGA_640X480.h_total
    changes = []

    async def bench(ctx):
        outputs = [getattr(dut, name) for name in TIMER_OUTPUTS]
        changes.append(tuple(ctx.get(s) for s in outputs) + (ctx.get(dut.x), ctx.get(dut.y)))
        async for values in ctx.changed(*outputs).sample(dut.x, dut.y):
            changes.append(tuple(values))

    sim = Simulator(dut)
    sim.add_clock(1e-6)
    sim.add_testbench(bench, background=True)
    sim.run_until(cycles * 1e-6)

    # run_until's deadline falls on a clock edge, which it takes: one cycle more
    want = _timer_model(VGA_640X480, cycles + 1)
    rows = np.stack([want[name].astype(int) for name in TIMER_OUTPUTS], axis=1)
    steps = np.flatnonzero(np.any(rows[1:] != rows[:-1], axis=1)) + 1
    starts = np.concatenate(([0], steps))
    expected = [tuple(rows[t]) + (int(want["x"][t]), int(want["y"][t])) for t in starts]
    deduped = [c for i, c in enumerate(changes) if i == 0 or c[:5] != changes[i - 1][:5]]
    assert deduped == expected
    edges = {name: [(x, y, now[k]) for (*was, _, _), (*now, x, y) in zip(deduped, deduped[1:])
                     if was[k] != now[k]]
             for k, name in enumerate(TIMER_OUTPUTS)}
    assert {(x, level) for x, _, level in edges["hsync"]} == {(656, 0), (752, 1)}
    assert len(edges["hsync"]) == 2 * (VGA_640X480.v_total + 3)
    vsync_edges = [(x, y) for x, y, _ in edges["vsync"]]
    assert vsync_edges == [(0, 490), (0, 492)]


@pytest.mark.parametrize("field,value,error", [
    ("h_active", 0, ValueError), ("v_sync", 0, ValueError), ("h_front", -1, ValueError),
    ("sync_active", 2, ValueError), ("h_back", 1.5, TypeError), ("v_active", True, TypeError)])
def test_timer_rejects_bad_timing(field, value, error):
    fields = dict(h_active=8, h_front=1, h_sync=2, h_back=1,
                  v_active=4, v_front=1, v_sync=1, v_back=1)
    fields[field] = value
    with unbuilt(), pytest.raises(error, match=f"timing.{field} must be "):
        VideoTimer(timing=VideoTiming(**fields))


def test_timer_rejects_what_is_not_a_timing():
    with unbuilt(), pytest.raises(TypeError, match="timing must be a VideoTiming, not"):
        VideoTimer(timing=(640, 480))


# -- the encoder ---------------------------------------------------------------

def _encode(inputs, name="encoder"):
    """TmdsEncoder's symbol for each ``(de, c, data)`` of ``inputs``."""
    dut = TmdsEncoder()
    out = []

    async def bench(ctx):
        for de, c, byte in list(inputs) + [(0, 0, 0)] * dut.latency:
            out.append(ctx.get(dut.symbol))
            ctx.set(dut.de, de)
            ctx.set(dut.c, c)
            ctx.set(dut.data, byte)
            await ctx.tick()

    simulate(dut, bench, name)
    return np.array(out[dut.latency:])


def _check_stream(inputs, symbols):
    """Decoding gives the inputs back; control periods send the tokens;
    data symbols are valid codes with at most 5 transitions; the running
    disparity from each control period stays in -8..8 at every symbol
    and the first data symbol after a control period is sent as with a
    disparity of 0 (bit 9 = NOT bit 8)."""
    de = np.array([i[0] for i in inputs], dtype=bool)
    c = np.array([i[1] for i in inputs])
    byte = np.array([i[2] for i in inputs])
    is_control, bits, data = decode_symbols(symbols)
    np.testing.assert_equal(is_control, ~de)
    np.testing.assert_equal(data[de], byte[de])
    np.testing.assert_equal(symbols[~de], np.array(TMDS_CONTROL)[c[~de]])
    np.testing.assert_equal(bits[~de], np.stack([c[~de] & 1, c[~de] >> 1], axis=1))
    assert valid_symbols(symbols).all()
    assert max(_transitions(int(s)) for s in symbols[de]) <= 5
    disparity = 0
    for k in np.flatnonzero(de):
        if k == 0 or not de[k - 1]:
            disparity = 0
            assert (symbols[k] >> 9 & 1) != (symbols[k] >> 8 & 1), f"symbol {k}"
        disparity += 2 * bin(int(symbols[k])).count("1") - 10
        assert -8 <= disparity <= 8, f"disparity {disparity} after symbol {k}"


def test_encoder_all_bytes():
    inputs = [(0, 0, 0)] + [(1, 0, b) for b in range(256)] + [(1, 0, b) for b in range(255, -1, -1)]
    symbols = _encode(inputs, "encoder_bytes")
    _check_stream(inputs, symbols)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_encoder_random_streams(seed):
    """Random bytes in random runs, extreme bytes (the disparity's worst
    case), and control periods with every ``c``."""
    rng = random.Random(seed)
    inputs = []
    while len(inputs) < 3000:
        for _ in range(rng.randrange(1, 40)):
            inputs.append((0, rng.randrange(4), rng.randrange(256)))
        extreme = rng.random() < 0.5
        for _ in range(rng.randrange(1, 200)):
            byte = rng.choice((0x00, 0xFF, 0x01, 0xFE, 0x10, 0xEF)) if extreme else rng.randrange(256)
            inputs.append((1, rng.randrange(4), byte))
    _check_stream(inputs, _encode(inputs, f"encoder_random_{seed}"))


def test_encoder_latency():
    with unbuilt():
        assert TmdsEncoder.latency == 1 == TmdsEncoder().latency


# -- the shifter and the serializer --------------------------------------------

def test_shifter_bit_order():
    """Random symbols on four lanes: the bits leave two a cycle, ``o0``
    first, least significant first, each symbol whole and once."""
    dut = TmdsShifter(lanes=4)
    rng = random.Random(5)
    symbols = [[rng.randrange(1024) for _ in range(4)] for _ in range(300)]
    bits, loads = [], []

    async def bench(ctx):
        taken = 0
        for lane in range(4):
            ctx.set(dut.i[lane], symbols[0][lane])
        for cycle in range(5 * len(symbols) + 5):
            bits.append((ctx.get(dut.o0), ctx.get(dut.o1)))
            load = ctx.get(dut.load)
            await ctx.tick()
            if load:
                loads.append(cycle)
                taken += 1
                for lane in range(4):
                    ctx.set(dut.i[lane], symbols[min(taken, len(symbols) - 1)][lane])

    simulate(dut, bench, "shifter")
    assert np.all(np.diff(loads) == 5)
    start = loads[0] + 1
    for lane in range(4):
        stream = [(b >> lane) & 1 for pair in bits[start:] for b in pair]
        words = [sum(bit << k for k, bit in enumerate(stream[10 * n:10 * n + 10]))
                 for n in range(len(stream) // 10)]
        assert words == [s[lane] for s in symbols[:len(words)]], f"lane {lane}"
    assert len(words) >= len(symbols) - 1


class _SerializerTop(Elaboratable):
    def elaborate(self, platform):
        m = Module()
        m.domains.pixel = ClockDomain()
        m.domains.tmds = ClockDomain()
        hdmi = platform.request("hdmi", 0, dir="-")
        m.submodules.serializer = TmdsSerializer(data_port=hdmi.d, clock_port=hdmi.clk)
        return m


def test_serializer_builds_for_ulx3s():
    """The serializer elaborates on the ECP5 (its DDR buffers need the
    platform): four ODDRX1F, one a pair, clocked by the tmds domain."""
    plan = ULX3S_85F_Platform().build(_SerializerTop(), name="top", do_build=False)
    rtlil = plan.files["top.il"]
    assert rtlil.count("ODDRX1F") == 4
    assert CLOCK_SYMBOL == 0b0000011111


def test_serializer_rejects_bad_ports():
    three, one = io.SimulationPort("o", 3), io.SimulationPort("o", 1)
    with unbuilt():
        with pytest.raises(ValueError, match="data_port must have 3 pins, not 1"):
            TmdsSerializer(data_port=one, clock_port=one)
        with pytest.raises(TypeError, match="clock_port must be an io.PortLike"):
            TmdsSerializer(data_port=three, clock_port=None)
        with pytest.raises(ValueError, match="lanes must be a positive integer, not 0"):
            TmdsShifter(lanes=0)


# -- the decoder on captures of the simulated encoders -------------------------

def _pattern(x, y):
    """A test picture's (red, green, blue) at pixel (x, y): values or Amaranth
    expressions alike."""
    return ((x * 11 + y * 5) & 0xFF, (x * 3 ^ y * 17) & 0xFF, (x + y * 29 + 7) & 0xFF)


class _ScreenSource(Elaboratable):
    """A timer, the test picture and three encoders: the board's video
    path without its frame buffer."""

    def __init__(self, timing):
        self.timer = VideoTimer(timing=timing)
        self.encoders = [TmdsEncoder() for _ in range(3)]    # blue, green, red

    def elaborate(self, platform):
        m = Module()
        m.submodules.timer = timer = self.timer
        red, green, blue = _pattern(timer.x, timer.y)
        for k, (encoder, value) in enumerate(zip(self.encoders, (blue, green, red))):
            m.submodules[f"encoder{k}"] = encoder
            m.d.comb += [encoder.data.eq(value), encoder.de.eq(timer.active)]
        m.d.comb += self.encoders[0].c.eq(Cat(timer.hsync, timer.vsync))
        return m


_CAPTURES = {}


def _capture(timing, frames=3):
    """The three channels' symbols over ``frames`` frames from reset, one a
    pixel: element ``t`` is pixel ``t``'s symbol, read one cycle after the
    timer showed that pixel (the encoders' latency)."""
    key = (timing, frames)
    if key not in _CAPTURES:
        dut = _ScreenSource(timing)
        out = []

        async def bench(ctx):
            for _ in range(frames * timing.h_total * timing.v_total):
                await ctx.tick()
                out.append([ctx.get(e.symbol) for e in dut.encoders])

        simulate(dut, bench, "screen")
        _CAPTURES[key] = np.array(out).T
    return _CAPTURES[key].copy()


def _picture(timing):
    y, x = np.mgrid[:timing.v_active, :timing.h_active]
    return np.stack(_pattern(x, y), axis=-1).astype(np.uint8)


@pytest.mark.parametrize("timing", [SMALL, SMALL_HIGH], ids=["low", "high"])
def test_decode_screen_from_any_start(timing):
    """Two frames cut from the capture at every offset of a frame (the
    first cycle, inside the picture, in either sync pulse, after one): the
    measured mode is the timer's, the picture the pattern's."""
    capture = _capture(timing)
    frame = timing.h_total * timing.v_total
    for offset in range(frame):
        blue, green, red = capture[:, offset:offset + 2 * frame]
        screen = decode_screen(blue, green, red, timing=timing)
        assert screen.timing == timing, offset
        assert screen.as_expected and screen.vsync_x == 0, offset
        assert not screen.extra_periods and screen.invalid_symbols == 0
        assert (screen.frame_start + offset) % frame == 0, offset
        np.testing.assert_equal(screen.picture, _picture(timing))


def test_decode_screen_vga_in_well_under_a_second():
    """A VGA capture of two frames (built from the encoder's symbols for
    every byte) decodes, its mode and picture exact, in well under a
    second."""
    table = _encode([(1, 0, b) for b in range(256)], "encoder_table")
    t = VGA_640X480
    cycle = np.arange(2 * t.h_total * t.v_total) + 12345
    x, y = cycle % t.h_total, (cycle // t.h_total) % t.v_total
    active = (x < t.h_active) & (y < t.v_active)
    hsync = ~((x >= t.h_sync_start) & (x < t.h_sync_start + t.h_sync))
    vsync = ~((y >= t.v_sync_start) & (y < t.v_sync_start + t.v_sync))
    tokens = np.array(TMDS_CONTROL)
    channels = [np.where(active, table[value], tokens[c]) for value, c in
                zip(_pattern(x, y)[::-1], (hsync + 2 * vsync, 0, 0))]
    begin = time.perf_counter()
    screen = decode_screen(*channels)
    elapsed = time.perf_counter() - begin
    assert screen.timing == VGA_640X480 and screen.as_expected
    np.testing.assert_equal(screen.picture, _picture(VGA_640X480))
    assert elapsed < 0.5, f"{elapsed:.3f} s"


def test_decode_screen_flags_extra_periods_and_invalid_symbols():
    capture = _capture(SMALL)
    frame = SMALL.h_total * SMALL.v_total
    blank = (SMALL.v_active + 1) * SMALL.h_total + 2         # a pixel of a blank line
    island = capture.copy()
    island[:, blank:blank + 4] = capture[:, 1:5]               # data symbols in blanking
    assert decode_screen(*island[:, :2 * frame], timing=SMALL).extra_periods
    preamble = capture.copy()
    preamble[1, blank:blank + 8] = TMDS_CONTROL[1]             # CTL0 set on green
    assert decode_screen(*preamble[:, :2 * frame], timing=SMALL).extra_periods
    noisy = capture.copy()
    noisy[2, 3:6] = 0b0101010101                               # not a DVI code
    screen = decode_screen(*noisy[:, :2 * frame], timing=SMALL)
    assert screen.invalid_symbols == 3 and not screen.extra_periods
    assert not decode_screen(*capture[:, :2 * frame], timing=VGA_640X480).as_expected


@pytest.mark.parametrize("start,length", [(1, 400), (30, 300), (200, 300), (250, 350), (0, 0)])
def test_decode_screen_without_a_whole_frame(start, length):
    """In SMALL (a frame of 336 pixels, VSYNC on 216..287): a capture that
    ends inside the picture after its first VSYNC, or before that picture,
    or one that holds a frame's picture but neither two VSYNC starts nor
    the next frame's start, or nothing: a ValueError that says so."""
    capture = _capture(SMALL)
    with pytest.raises(ValueError, match="no whole frame"):
        decode_screen(*capture[:, start:start + length], timing=SMALL)


def test_decode_symbols_rejects_bad_input():
    with pytest.raises(ValueError, match="10-bit"):
        decode_symbols([1024])
    with pytest.raises(ValueError, match="1-D"):
        decode_symbols([[1, 2]])
    with pytest.raises(ValueError, match="differ in length"):
        decode_screen([1, 2], [1], [1])
    with pytest.raises(TypeError, match="timing must be a VideoTiming"):
        decode_screen([1], [1], [1], timing="vga")
    assert valid_symbols(np.arange(1024)).sum() == 460 + 4
