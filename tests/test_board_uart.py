"""The serial line: the receiver takes every character a Python sender
bit-bangs, at the exact rate and 2 % off, back to back and with idle gaps;
it flags a bad stop bit and ignores a glitch; the transmitter's waveform
is 8N1, ten bits a character and back to back; and the two talk to each
other. ``HSHADE_VCD=DIR`` writes each run's waveform."""

import random
import re

import pytest
from amaranth.hdl import Module

from hshade.formats.board import UART_DIVISOR
from hshade.hdl.board.uart import CHARACTER_BITS, MIN_DIVISOR, UartRx, UartTx
from board_bench import simulate
from uart_line import (char_segments, decode_line, frame_bits, line_levels, random_gaps,
                       sample_segments)
from unbuilt import unbuilt


# -- simulation --------------------------------------------------------------

def receive(divisor, levels, name):
    """The beats of a receiver fed ``levels``, one a clock: a list of
    ``(clock, data, error)``; and the receiver."""
    dut = UartRx(divisor=divisor)
    beats = []

    async def bench(ctx):
        for cycle, level in enumerate(levels):
            ctx.set(dut.rx, level)
            if ctx.get(dut.o.valid):
                beats.append((cycle, ctx.get(dut.o.payload.data), ctx.get(dut.o.payload.error)))
            await ctx.tick()

    simulate(dut, bench, name)
    return dut, beats


def transmit(divisor, byte_gaps, name, *, lead=5, tail=None):
    """The line a transmitter drives, one level a clock, while a source
    offers ``byte_gaps`` (``(byte, idle clocks before it)``) after
    ``lead`` clocks with ``valid`` low; ``ready`` in each clock; and the
    clocks bytes were taken."""
    dut = UartTx(divisor=divisor)
    levels, readies, taken = [], [], []
    tail = 2 * CHARACTER_BITS * divisor if tail is None else tail

    async def bench(ctx):
        def clock(valid, byte=0):
            ctx.set(dut.i.valid, valid)
            ctx.set(dut.i.payload, byte)
            levels.append(ctx.get(dut.tx))
            ready = ctx.get(dut.i.ready)
            readies.append(ready)
            if valid and ready:
                taken.append(len(levels) - 1)
            return ready

        for _ in range(lead):
            clock(0)
            await ctx.tick()
        for byte, gap in byte_gaps:
            for _ in range(gap):
                clock(0)
                await ctx.tick()
            while not clock(1, byte):
                await ctx.tick()
            await ctx.tick()
        for _ in range(tail):
            clock(0)
            await ctx.tick()

    simulate(dut, bench, name)
    return levels, readies, taken


def random_bytes(n, seed):
    rng = random.Random(seed)
    return [rng.randrange(256) for _ in range(n)]


# -- the receiver ------------------------------------------------------------

@pytest.mark.parametrize("divisor,n,most_gap,seed", [(8, 200, 0, 1), (8, 200, 30, 2),
                                                     (UART_DIVISOR, 60, 80, 3)])
def test_rx_exact_rate(divisor, n, most_gap, seed):
    """Every byte, in order, no error, each beat ``latency`` clocks after
    its start edge; back to back (no gap) and with whole-clock gaps."""
    rng = random.Random(seed)
    data = random_bytes(n, seed)
    gaps = [round(g) for g in random_gaps(rng, n, most=most_gap)] if most_gap else None
    levels, starts = line_levels(data, period=divisor, gaps=gaps)
    dut, beats = receive(divisor, levels, f"uart_rx_exact_{seed}")
    assert [b[1] for b in beats] == data
    assert [b[2] for b in beats] == [0] * n
    assert [b[0] - s for b, s in zip(beats, starts)] == [dut.latency] * n


@pytest.mark.parametrize("divisor", [MIN_DIVISOR, 8, UART_DIVISOR])
@pytest.mark.parametrize("rate", [0.98, 1.02])
@pytest.mark.parametrize("most_gap", [0, 2.5])
def test_rx_rate_error(divisor, rate, most_gap):
    """A sender 2 % slow or fast, its edges at every phase of our clock,
    back to back and with gaps of fractions of a bit: every byte."""
    seed = int(rate * 100) + divisor + int(most_gap * 10)
    rng = random.Random(seed)
    n = 40 if divisor == UART_DIVISOR else 120
    data = random_bytes(n, seed)
    period = divisor / rate
    gaps = random_gaps(rng, n, most=most_gap * period) if most_gap else None
    levels, _ = line_levels(data, period=period, gaps=gaps, phase=rng.random())
    _, beats = receive(divisor, levels, f"uart_rx_rate_{divisor}_{rate}_{most_gap}")
    assert [b[1] for b in beats] == data
    assert [b[2] for b in beats] == [0] * n


@pytest.mark.parametrize("held_low", [0, 25])
def test_rx_framing_error(held_low):
    """A character whose stop bit is low gives a beat with ``error`` set;
    if the line then stays low (a break, ``held_low`` bits more) no more
    beats come, and the next character after the line goes high is
    received."""
    divisor = 8
    segments = [(1, 3 * divisor, False), *char_segments(0x5A, divisor),
                *char_segments(0x3C, divisor, stop=0), (0, held_low * divisor, False),
                (1, divisor, False)]
    for byte in (0xC3, 0x00, 0xFF):
        segments += char_segments(byte, divisor)
    levels, _ = sample_segments(segments + [(1, 3 * divisor, False)])
    _, beats = receive(divisor, levels, f"uart_rx_framing_{held_low}")
    assert [(b[1], b[2]) for b in beats] == [(0x5A, 0), (0x3C, 1), (0xC3, 0), (0x00, 0),
                                             (0xFF, 0)]


@pytest.mark.parametrize("divisor", [8, UART_DIVISOR])
def test_rx_glitch_is_not_a_start(divisor):
    """Low pulses shorter than half a bit, each alone on an idle line, give
    no beat; a character after them is received. A pulse one clock longer
    is a start (of 0xFF): the threshold is ``start_delay``."""
    with unbuilt():
        shortest_start = UartRx(divisor=divisor).start_delay + 1
    assert shortest_start - 1 < divisor / 2 <= shortest_start
    levels = [1] * (2 * divisor)
    for width in range(1, shortest_start):
        levels += [0] * width + [1] * (2 * divisor)
    tail, _ = line_levels([0xA5], period=divisor, lead=1)
    levels += tail + [0] * shortest_start + [1] * (12 * divisor)
    _, beats = receive(divisor, levels, f"uart_rx_glitch_{divisor}")
    assert [(b[1], b[2]) for b in beats] == [(0xA5, 0), (0xFF, 0)]


# -- the transmitter ---------------------------------------------------------

@pytest.mark.parametrize("divisor", [8, UART_DIVISOR])
def test_tx_back_to_back(divisor):
    """Bytes always waiting: idle high after reset, then each byte's 8N1
    character, bit by bit ``divisor`` clocks, back to back, then idle."""
    data = random_bytes(40 if divisor == 8 else 12, divisor)
    lead = 5
    levels, _, taken = transmit(divisor, [(b, 0) for b in data], f"uart_tx_b2b_{divisor}",
                                lead=lead)
    assert taken[0] == lead
    first = lead + 1
    assert levels[:first] == [1] * first
    expected = [bit for b in data for bit in frame_bits(b) for _ in range(divisor)]
    assert levels[first:first + len(expected)] == expected
    assert set(levels[first + len(expected):]) == {1}
    found = decode_line(levels, divisor)
    assert [(f[1], f[2]) for f in found] == [(b, 1) for b in data]
    starts = [f[0] for f in found]
    period = CHARACTER_BITS * divisor
    with unbuilt():
        assert UartTx(divisor=divisor).character_period == period
    assert [b - a for a, b in zip(starts, starts[1:])] == [period] * (len(data) - 1)
    assert [t + 1 for t in taken] == starts


def test_tx_random_gaps():
    """Bytes offered after random idle gaps: each character is its 8N1
    waveform, ten bits of ``divisor`` clocks, starting the clock after its
    byte is taken; ``ready`` is low while a character is on the line but
    in its stop bit's last clock."""
    divisor, rng = 8, random.Random(11)
    data = random_bytes(80, 11)
    gaps = [0 if rng.random() < 0.4 else rng.randrange(3 * CHARACTER_BITS * divisor)
            for _ in data]
    levels, readies, taken = transmit(divisor, list(zip(data, gaps)), "uart_tx_gaps")
    found = decode_line(levels, divisor)
    assert [(f[1], f[2]) for f in found] == [(b, 1) for b in data]
    period = CHARACTER_BITS * divisor
    for (start, byte, _), took in zip(found, taken):
        assert start == took + 1
        assert levels[start:start + period] == [bit for bit in frame_bits(byte)
                                                for _ in range(divisor)]
    busy = {c for start, _, _ in found for c in range(start, start + period - 1)}
    assert readies == [int(c not in busy) for c in range(len(readies))]


# -- both ends ---------------------------------------------------------------

def test_loopback():
    """A transmitter's line into a receiver: every byte back, in order,
    with bytes offered back to back and after random gaps."""
    divisor, rng = 8, random.Random(21)
    data = random_bytes(300, 21)
    gaps = [0 if rng.random() < 0.5 else rng.randrange(2 * CHARACTER_BITS * divisor)
            for _ in data]
    m = Module()
    m.submodules.tx = tx = UartTx(divisor=divisor)
    m.submodules.rx = rx = UartRx(divisor=divisor)
    m.d.comb += rx.rx.eq(tx.tx)
    beats = []

    async def bench(ctx):
        async def clock(valid, byte=0):
            ctx.set(tx.i.valid, valid)
            ctx.set(tx.i.payload, byte)
            ready = ctx.get(tx.i.ready)
            if ctx.get(rx.o.valid):
                beats.append((ctx.get(rx.o.payload.data), ctx.get(rx.o.payload.error)))
            await ctx.tick()
            return ready

        for byte, gap in zip(data, gaps):
            for _ in range(gap):
                await clock(0)
            while not await clock(1, byte):
                pass
        for _ in range(2 * CHARACTER_BITS * divisor):
            await clock(0)

    simulate(m, bench, "uart_loopback")
    assert beats == [(b, 0) for b in data]


# -- parameters --------------------------------------------------------------

@pytest.mark.parametrize("component", [UartRx, UartTx])
@pytest.mark.parametrize("divisor", [3, 0, -8, 8.0, "8", True, None])
def test_bad_divisor(component, divisor):
    message = f"divisor must be .*not {re.escape(repr(divisor))}$"
    with unbuilt(), pytest.raises(ValueError, match=message):
        component(divisor=divisor)
