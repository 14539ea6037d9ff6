"""The fixed-point format :class:`Fixed`, the formats several units share,
and the width and parameter helpers every configuration uses.

Fixed-point convention: a value ``v`` in a format with ``frac_bits`` F is held
as the integer ``raw = v * 2**F``. Rounding is always *half up*:
``floor(v * 2**F + 1/2)``.
"""

from dataclasses import dataclass

import numpy as np


__all__ = ["Fixed", "NORMAL", "DOT", "INTENSITY", "SCREEN_DEPTH", "quantize_unit", "signed_width"]


def signed_width(lo, hi):
    """Width of the narrowest two's complement integer holding ``lo..hi``."""
    width = 1
    while not (-(1 << (width - 1)) <= lo and hi < (1 << (width - 1))):
        width += 1
    return width


def unsigned_width(hi):
    return max(1, int(hi).bit_length())


def _check_int(name, value, lo, hi=None):
    """Raise a one-line ``TypeError``/``ValueError`` naming the bad parameter."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"{name} must be an integer, not {value!r}")
    if value < lo or (hi is not None and value > hi):
        bound = f"at least {lo}" if hi is None else f"from {lo} to {hi}"
        raise ValueError(f"{name} must be {bound}, not {value}")


def _check_pow2(name, value, lo, hi):
    _check_int(name, value, lo, hi)
    if value & (value - 1):
        raise ValueError(f"{name} must be a power of two, not {value}")


@dataclass(frozen=True)
class Fixed:
    """A fixed-point number format: ``int_bits`` integer bits (not counting the
    sign) and ``frac_bits`` fractional bits."""
    name: str
    signed: bool
    int_bits: int
    frac_bits: int

    @property
    def width(self):
        return self.int_bits + self.frac_bits + self.signed

    @property
    def shape(self):
        from amaranth.hdl import signed, unsigned
        return (signed if self.signed else unsigned)(self.width)

    @property
    def one(self):
        """The raw integer of 1.0."""
        return 1 << self.frac_bits

    @property
    def raw_min(self):
        return -(1 << (self.width - 1)) if self.signed else 0

    @property
    def raw_max(self):
        return (1 << (self.width - 1)) - 1 if self.signed else (1 << self.width) - 1

    def quantize(self, x):
        """Round real values to raw integers (half up), saturating."""
        raw = np.floor(np.asarray(x, dtype=np.float64) * self.one + 0.5)
        return np.clip(raw, self.raw_min, self.raw_max).astype(np.int64)

    def to_float(self, raw):
        return np.asarray(raw, dtype=np.float64) / self.one


#: A component of a normal vector (unit length has components in [-1, 1]).
NORMAL = Fixed("normal", signed=True, int_bits=1, frac_bits=14)
#: A clamped dot product, N.L or N.H, in [0, 2); also the power unit's in/out.
DOT = Fixed("dot", signed=False, int_bits=1, frac_bits=15)
#: One colour channel at the output of the shading module.
INTENSITY = Fixed("intensity", signed=False, int_bits=0, frac_bits=8)
#: Screen depth from the host, [0, 1): 0 is nearest.
SCREEN_DEPTH = Fixed("screen_depth", signed=False, int_bits=0, frac_bits=16)


def quantize_unit(v):
    """Round unit vectors ``v`` (3,) or (..., 3) to :data:`NORMAL`, keeping
    each one's length as close to 1 as the format allows.

    Rounding each component to nearest (:meth:`Fixed.quantize`) leaves a
    unit vector's length off 1 by up to a few 10^-5 (the default light's L
    comes out 0.9999727 long), and the light unit does not normalize L or
    H: (N.H)^n multiplies H's relative length error by n, so at n = 255 each
    10^-5 of it costs 0.65 LSB of 8 bits on a full-scale highlight. Of the
    eight vectors
    whose components are each the floor or the ceiling of v's (within the
    NORMAL range), this picks the one whose length is closest to 1; ties go
    to the one nearest v, then to the larger component (as half-up rounding
    would). The vertex normals are rounded per component: the pixel unit
    normalizes them. Returns raw int64 of v's shape.
    """
    v = np.asarray(v, dtype=np.float64)
    if v.shape[-1:] != (3,):
        raise ValueError(f"unit vectors must have 3 components, not shape {v.shape}")
    scaled = v * NORMAL.one
    low = np.clip(np.floor(scaled), NORMAL.raw_min, NORMAL.raw_max)
    high = np.clip(np.ceil(scaled), NORMAL.raw_min, NORMAL.raw_max)
    # candidate k takes the ceiling of component i where bit i of k is set;
    # k = 7 (every ceiling) first, so that a full tie keeps the larger ones
    picks = (np.arange(7, -1, -1)[:, None] >> np.arange(3)) & 1            # (8, 3)
    cand = np.where(picks.astype(bool), high[..., None, :], low[..., None, :])  # (..., 8, 3)
    off_length = np.abs(np.sqrt(np.sum(cand * cand, axis=-1)) - NORMAL.one)
    off_vector = np.sum((cand - scaled[..., None, :]) ** 2, axis=-1)
    # lexicographic minimum: the length first, then the distance to v
    order = np.lexsort((off_vector, off_length), axis=-1)[..., :1]
    best = np.take_along_axis(cand, order[..., None], axis=-2)[..., 0, :]
    return best.astype(np.int64)
