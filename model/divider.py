"""Model of :mod:`hshade.hdl.divider`."""

import numpy as np

from ..formats import DividerConfig
from .arith import as_int, shift_round
from .exp2 import exp2_mantissa
from .log2 import log2


__all__ = ["divide", "divide_ideal"]


def divide(a, b, cfg=DividerConfig()):
    """Raw quotients of integers ``a / b`` and the ``div_zero`` flag."""
    a, b = np.broadcast_arrays(as_int(a), as_int(b))
    lo = -(1 << (cfg.a_width - 1)) if cfg.a_signed else 0
    hi = (1 << (cfg.a_width - cfg.a_signed)) - 1
    if np.any((a < lo) | (a > hi)):
        raise ValueError(f"divider: A out of the {cfg.a_width}-bit range")
    a_neg = a < 0
    a_mag = np.abs(a)
    log_b, b_zero = log2(b, cfg.log2)
    # the RTL's neg_log register keeps exp2.in_width bits; for B = 0 the value
    # is garbage there and here alike, and masked below
    neg_log = _wrap_signed(-log_b, cfg.exp2.in_width)
    mant, exp = exp2_mantissa(neg_log, cfg.exp2)
    prod = a_mag * mant
    mag, _ = shift_round(prod, exp + (cfg.quot_frac - cfg.mant_frac), out_width=cfg.quot_mag_width)
    mag = np.where(b_zero, np.where(a_mag == 0, 0, cfg.quot_max), mag)
    return np.where(a_neg, -mag, mag), b_zero


def _wrap_signed(x, width):
    x = as_int(x) & ((1 << width) - 1)
    return np.where(x >> (width - 1), x - (1 << width), x)


def divide_ideal(a, b, cfg=DividerConfig()):
    """float64 a / b in real units (``inf`` for b = 0)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.asarray(a, dtype=np.float64) / np.asarray(b, dtype=np.float64)
