"""Model of :mod:`hshade.hdl.log2`: the same integers, step by step."""

import math

import numpy as np

from ..formats import Log2Config
from .arith import as_int, leading_one, round_shift_right


__all__ = ["log2", "log2_ideal"]


def log2(x, cfg=Log2Config()):
    """Raw log2 values and the zero flag of raw inputs ``x``."""
    x = as_int(x)
    if x.size and (x.min() < 0 or x.max() >> cfg.width != 0):
        raise ValueError(f"log2 input out of the {cfg.width}-bit unsigned range")
    table = cfg.table
    base_t, slope_t = np.array(table.base, np.int64), np.array(table.slope, np.int64)
    # 1: leading one
    e = leading_one(x, cfg.width)
    # 2: normalized mantissa, table read
    mant = (x << (cfg.width - 1 - e)) & ((1 << cfg.mant_bits) - 1)
    index = mant >> cfg.rem_bits
    rem = mant & ((1 << cfg.rem_bits) - 1)
    # 3-5: interpolation, rounding, integer part
    prod = slope_t[index] * rem
    frac = round_shift_right(base_t[index] + round_shift_right(prod, cfg.rem_bits),
                             cfg.guard_bits)
    value = ((e - cfg.frac_bits) << cfg.log_frac) + frac
    zero = x == 0
    return np.where(zero, cfg.log_zero, value), zero


def log2_ideal(x, cfg=Log2Config()):
    """float64 log2 of the real value of raw inputs (``-inf`` for 0)."""
    with np.errstate(divide="ignore"):
        return np.log2(np.asarray(x, dtype=np.float64) / (1 << cfg.frac_bits))
