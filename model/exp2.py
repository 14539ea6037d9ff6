"""Model of :mod:`hshade.hdl.exp2`."""

import numpy as np

from ..formats import Exp2Config
from .arith import as_int, round_shift_right, shift_round


__all__ = ["exp2_mantissa", "exp2", "exp2_ideal"]


def exp2_mantissa(y, cfg):
    """``(mant, exp)`` with 2^y ~ mant * 2^(exp - mant_frac)."""
    y = as_int(y)
    table = cfg.table
    base_t, slope_t = np.array(table.base, np.int64), np.array(table.slope, np.int64)
    frac = y & ((1 << cfg.in_frac) - 1)
    index = frac >> cfg.rem_bits
    rem = frac & ((1 << cfg.rem_bits) - 1)
    exp = y >> cfg.in_frac
    mant = (1 << cfg.mant_frac) + base_t[index] + round_shift_right(slope_t[index] * rem,
                                                                     cfg.rem_bits)
    return mant, exp


def exp2(y, cfg=Exp2Config()):
    """Raw 2^y of raw log values ``y``: ``(value, overflow)``."""
    y = as_int(y)
    lo, hi = -(1 << (cfg.in_width - 1)), (1 << (cfg.in_width - 1)) - 1
    if y.size and (y.min() < lo or y.max() > hi):
        raise ValueError(f"exp2 input out of the {cfg.in_width}-bit signed range")
    mant, exp = exp2_mantissa(y, cfg)
    if exp.size and exp.max() > cfg.exp_max:
        raise ValueError(f"exp2 input above the unit's exp_bound {cfg.exp_max}")
    return shift_round(mant, exp + (cfg.out_frac - cfg.mant_frac), out_width=cfg.out_width)


def exp2_ideal(y, cfg=Exp2Config()):
    """float64 2^y of raw log values, in real units (not saturated)."""
    return np.exp2(np.asarray(y, dtype=np.float64) / (1 << cfg.in_frac))
