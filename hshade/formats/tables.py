"""Interpolated function tables: log2(1 + t) and 2^t - 1 on t in [0, 1),
piecewise linear, for the log2 and exp2 units."""

from dataclasses import dataclass
from functools import lru_cache
import math

from .fixed import unsigned_width


__all__ = ["InterpTable", "log2_table", "exp2_table"]


@dataclass(frozen=True)
class InterpTable:
    """A piecewise-linear table of f(t), t in [0, 1), in ``size`` intervals.

    Entry i holds ``base[i]`` (the value at the start of interval i, raised or
    lowered by half the chord's deviation so the error is balanced, the
    minimax line of that slope) and ``slope[i]`` (the chord's rise over the
    interval). Both are integers scaled by ``2**frac_bits``. Interval 0 is not
    corrected so that f(0) is exact: log2(1) = 0 and 2^0 = 1.
    """
    base: tuple
    slope: tuple
    frac_bits: int

    @property
    def size(self):
        return len(self.base)

    @property
    def base_width(self):
        return unsigned_width(max(self.base))

    @property
    def slope_width(self):
        return unsigned_width(max(self.slope))

    @property
    def word_width(self):
        return self.base_width + self.slope_width

    def words(self):
        """Memory contents: ``slope`` above ``base`` in one word per entry."""
        return [(s << self.base_width) | b for b, s in zip(self.base, self.slope)]


def _interp_table(func, deriv_inv, size, frac_bits, kind):
    scale = 1 << frac_bits
    base, slope = [], []
    h = 1.0 / size
    for i in range(size):
        a, b = i * h, (i + 1) * h
        if kind == "mitchell":       # log2(1+t) ~ t and 2^t ~ 1+t: the identity
            fa, m = a, 1.0
        else:
            fa, m = func(a), (func(b) - func(a)) / h
        dev = 0.0
        if kind == "minimax" and i > 0:
            t = deriv_inv(m)         # where the curve is parallel to the chord
            dev = func(t) - (fa + m * (t - a))
        base.append(int(math.floor((fa + dev / 2) * scale + 0.5)))
        slope.append(int(math.floor(m * h * scale + 0.5)))
    if min(base) < 0 or min(slope) < 0:
        raise AssertionError("interpolation table entries must be non-negative")
    return InterpTable(tuple(base), tuple(slope), frac_bits)


@lru_cache(maxsize=None)
def log2_table(size, frac_bits, kind="minimax"):
    """log2(1 + t) for the mantissa t of a normalized number."""
    return _interp_table(lambda t: math.log2(1.0 + t),
                         lambda m: 1.0 / (m * math.log(2.0)) - 1.0,
                         size, frac_bits, kind)


@lru_cache(maxsize=None)
def exp2_table(size, frac_bits, kind="minimax"):
    """2^t - 1 for the fractional part t of a log value (the leading 1 is
    implicit)."""
    return _interp_table(lambda t: 2.0 ** t - 1.0,
                         lambda m: math.log2(m / math.log(2.0)),
                         size, frac_bits, kind)
