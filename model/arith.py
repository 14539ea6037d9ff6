"""NumPy twins of :mod:`hshade.hdl.arith`: the same integers, vectorized.

All arrays are ``np.int64``; the configurations keep every intermediate below
63 bits.
"""

import numpy as np


__all__ = ["as_int", "leading_one", "round_shift_right", "floor_at_min", "shift_round"]


def as_int(x):
    return np.asarray(x, dtype=np.int64)


def leading_one(x, width):
    """Position of the most significant set bit of ``x`` (0 for ``x == 0``)."""
    x = as_int(x)
    if width > 53:
        pos = np.zeros_like(x)
        for i in range(1, width):
            pos = np.where((x >> i) & 1, i, pos)
        return pos
    # the bits the RTL sees, x mod 2^width, are below 2^53: exact in
    # float64, whose exponent is then the position of the leading one
    _, exp = np.frexp((x & ((1 << width) - 1)).astype(np.float64))
    return np.asarray(np.maximum(exp.astype(np.int64) - 1, 0))


def round_shift_right(value, bits):
    """``floor(value / 2**bits + 1/2)``, for a constant ``bits``."""
    if bits == 0:
        return as_int(value)
    return (as_int(value) + (1 << (bits - 1))) >> bits


def floor_at_min(value, width):
    """``max(value, -2**(width - 1))``, for ``value`` below ``2**(width - 1)``."""
    value = as_int(value)
    if value.size and value.max() >= 1 << (width - 1):
        raise ValueError(f"floor_at_min: a value is {width} bits or wider above 0")
    return np.maximum(value, -(1 << (width - 1)))


def shift_round(value, shift, *, out_width):
    """``floor(value * 2**shift + 1/2)`` saturated to ``out_width`` bits.

    Returns ``(result, overflow)``.
    """
    value, shift = np.broadcast_arrays(as_int(value), as_int(shift))
    left = value << np.maximum(shift, 0)
    right_bits = np.maximum(-shift, 0)
    half = np.where(right_bits > 0, np.left_shift(1, np.maximum(right_bits - 1, 0)), 0)
    scaled = np.where(shift >= 0, left, (value + half) >> right_bits)
    out_max = (1 << out_width) - 1
    overflow = scaled > out_max
    return np.where(overflow, out_max, scaled), overflow
