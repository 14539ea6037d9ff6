"""A serial line in Python: the levels a bit-banging sender puts on it,
one a clock, at any rate and phase against the receiver's clock, and a
reference decoder of a sampled line (8N1, as :mod:`hshade.hdl.board.uart`)."""

from hshade.hdl.board.uart import CHARACTER_BITS


__all__ = ["frame_bits", "char_segments", "sample_segments", "line_levels", "decode_line",
           "random_gaps"]


def frame_bits(byte, stop=1):
    """The bits of one character on the line: start, data LSB first, stop."""
    return [0] + [(byte >> k) & 1 for k in range(8)] + [stop]


def char_segments(byte, period, stop=1):
    """One character as ``(level, clocks, is_start)`` segments."""
    return [(bit, period, j == 0) for j, bit in enumerate(frame_bits(byte, stop))]


def sample_segments(segments, phase=0.0):
    """The line's level in each clock over ``segments`` (their lengths
    floats: the sender's clock need not be ours); clock ``n`` shows the
    level at time ``n + phase``. Returns the levels and the clock where
    each start bit shows first."""
    levels, starts, end = [], [], 0.0
    for level, length, is_start in segments:
        end += length
        if is_start and len(levels) + phase < end:
            starts.append(len(levels))
        while len(levels) + phase < end:
            levels.append(level)
    return levels, starts


def line_levels(chars, *, period, gaps=None, phase=0.0, lead=3.0):
    """:func:`sample_segments` of a sender whose bit lasts ``period``
    clocks sending ``chars``, each a byte or ``(byte, stop)``, the idle gap
    before each ``gaps[k]`` clocks (default none), after ``lead`` idle
    bits and before three."""
    segments = [(1, lead * period, False)]
    for k, char in enumerate(chars):
        byte, stop = char if isinstance(char, tuple) else (char, 1)
        if gaps is not None and gaps[k]:
            segments.append((1, gaps[k], False))
        segments += char_segments(byte, period, stop)
    segments.append((1, 3 * period, False))
    return sample_segments(segments, phase)


def decode_line(levels, divisor):
    """The characters on a line sampled each clock, found as a receiver
    finds them (a falling edge, then each bit at mid-bit): a list of
    ``(start clock, byte, stop bit)``."""
    found, n = [], 1
    while n < len(levels):
        if not (levels[n - 1] == 1 and levels[n] == 0):
            n += 1
            continue
        samples = [n + divisor // 2 + j * divisor for j in range(CHARACTER_BITS)]
        if samples[-1] >= len(levels):
            raise AssertionError(f"the character starting at clock {n} is cut off")
        bits = [levels[s] for s in samples]
        assert bits[0] == 0, f"a glitch at clock {n}"
        found.append((n, sum(bit << k for k, bit in enumerate(bits[1:9])), bits[9]))
        n = samples[-1] + 1
    return found


def random_gaps(rng, n, *, most, back_to_back=0.3):
    """``n`` idle gaps of 0 to ``most`` clocks (floats), a share of them
    zero so runs of characters go back to back."""
    return [0.0 if rng.random() < back_to_back else rng.uniform(0, most) for _ in range(n)]
