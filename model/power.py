"""Model of :mod:`hshade.hdl.power`."""

import numpy as np

from ..formats import PowerConfig, DOT
from .arith import as_int, floor_at_min
from .exp2 import exp2
from .log2 import log2


__all__ = ["scale_log", "power", "power_ideal"]


def scale_log(log_x, n, cfg):
    """``max(n * min(log_x, 0), -exp_clamp)``, as :func:`hshade.hdl.power.scale_log`."""
    scaled = as_int(n) * np.minimum(as_int(log_x), 0)
    return floor_at_min(scaled, cfg.exp2.in_width)      # -exp_clamp, exp2's least input


def power(x, n, cfg=PowerConfig()):
    """Raw x^n (:data:`DOT` format) of raw x and integer n."""
    x, n = np.broadcast_arrays(as_int(x), as_int(n))
    if np.any((n < 0) | (n >> cfg.n_width != 0)):
        raise ValueError(f"power: n out of range 0..{(1 << cfg.n_width) - 1}")
    log_x, zero = log2(x, cfg.log2)
    value, _ = exp2(scale_log(log_x, n, cfg), cfg.exp2)
    return np.where(zero, 0, value)


def power_ideal(x, n, cfg=PowerConfig()):
    """float64 x^n of the real value of raw x (x > 1 taken as 1)."""
    xf = np.minimum(np.asarray(x, dtype=np.float64) / DOT.one, 1.0)
    return xf ** np.asarray(n, dtype=np.float64)
