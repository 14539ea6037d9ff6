"""Every number format, unit configuration and table of hshade, defined once.

The RTL (:mod:`hshade.hdl`) and the model (:mod:`hshade.model`) both import
this module, so the two can only disagree in arithmetic, never in a constant.

Fixed-point convention: a value ``v`` in a format with ``frac_bits`` F is held
as the integer ``raw = v * 2**F``. Rounding is always *half up*:
``floor(v * 2**F + 1/2)``.
"""

from dataclasses import dataclass, field
from fractions import Fraction
from functools import lru_cache
import math

import numpy as np


__all__ = [
    "Fixed", "NORMAL", "DOT", "INTENSITY", "SCREEN_DEPTH", "quantize_unit",
    "Log2Config", "Exp2Config", "DividerConfig", "PowerConfig",
    "InterpTable", "log2_table", "exp2_table", "signed_width",
]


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



# -- interpolated function tables -------------------------------------------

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


# -- unit configurations ----------------------------------------------------
#
# Each unit's configuration is validated here, once, and derives every width
# that the RTL and the model need.

TABLE_KINDS = ("minimax", "mitchell")


@dataclass(frozen=True)
class Log2Config:
    """log2 of an unsigned ``width``-bit number with ``frac_bits`` fractional bits.

    The result is a signed log value with ``log_frac`` fractional bits. The
    mantissa table has ``table_size`` intervals and ``guard_bits`` extra
    fractional bits, rounded off at the end.
    """
    width: int = 16
    frac_bits: int = 15
    log_frac: int = 16
    table_size: int = 64
    guard_bits: int = 2
    table_kind: str = "minimax"

    def __post_init__(self):
        _check_int("width", self.width, 2, 32)
        _check_int("frac_bits", self.frac_bits, 0, self.width)
        _check_int("log_frac", self.log_frac, 1, 24)
        _check_pow2("table_size", self.table_size, 2, 1 << (self.width - 1))
        _check_int("guard_bits", self.guard_bits, 0, 8)
        if self.table_kind not in TABLE_KINDS:
            raise ValueError(f"table_kind must be one of {TABLE_KINDS}, not {self.table_kind!r}")

    @property
    def index_bits(self):
        return self.table_size.bit_length() - 1

    @property
    def mant_bits(self):
        """Bits below the leading one of a normalized input."""
        return self.width - 1

    @property
    def rem_bits(self):
        """Mantissa bits below the table index, used to interpolate."""
        return self.mant_bits - self.index_bits

    @property
    def table(self):
        return log2_table(self.table_size, self.log_frac + self.guard_bits, self.table_kind)

    @property
    def log_min(self):
        """The raw log of the smallest non-zero input (1 LSB)."""
        return -self.frac_bits << self.log_frac

    @property
    def log_max(self):
        return ((self.width - self.frac_bits) << self.log_frac) - 1

    @property
    def log_width(self):
        # one more negative code for the flagged log2(0)
        return signed_width(self.log_min - 1, self.log_max)

    @property
    def log_zero(self):
        """The value reported (with the ``zero`` flag) for log2(0)."""
        return -(1 << (self.log_width - 1))


@dataclass(frozen=True)
class Exp2Config:
    """2^y of a signed log value (``in_width`` bits, ``in_frac`` fractional) to
    an unsigned ``out_width``-bit number with ``out_frac`` fractional bits.

    The mantissa 2^frac(y) is interpolated from a table of ``table_size``
    intervals held with ``mant_frac`` fractional bits, then shifted by
    floor(y). Results above the output range saturate (flagged); results
    below half an LSB round to 0.
    """
    in_width: int = 16
    in_frac: int = 11
    out_width: int = 16
    out_frac: int = 8
    table_size: int = 64
    mant_frac: int = 18
    table_kind: str = "minimax"
    #: The largest floor(y) the user of the unit will present; a smaller
    #: bound than the input format's narrows the output shifter. (The power
    #: unit and the divider only present y <= 0.)
    exp_bound: int = None

    def __post_init__(self):
        _check_int("in_width", self.in_width, 2, 32)
        _check_int("in_frac", self.in_frac, 1, self.in_width - 1)
        _check_int("out_width", self.out_width, 1, 48)
        _check_int("out_frac", self.out_frac, 0, 40)
        _check_pow2("table_size", self.table_size, 2, 1 << self.in_frac)
        _check_int("mant_frac", self.mant_frac, 4, 24)
        if self.exp_bound is not None:
            _check_int("exp_bound", self.exp_bound, self.exp_min, None)
        if self.table_kind not in TABLE_KINDS:
            raise ValueError(f"table_kind must be one of {TABLE_KINDS}, not {self.table_kind!r}")

    @property
    def index_bits(self):
        return self.table_size.bit_length() - 1

    @property
    def rem_bits(self):
        return self.in_frac - self.index_bits

    @property
    def table(self):
        return exp2_table(self.table_size, self.mant_frac, self.table_kind)

    @property
    def exp_min(self):
        """Smallest floor(y)."""
        return -(1 << (self.in_width - 1 - self.in_frac))

    @property
    def exp_max(self):
        top = (1 << (self.in_width - 1 - self.in_frac)) - 1
        return top if self.exp_bound is None else min(top, self.exp_bound)

    @property
    def exp_width(self):
        return self.in_width - self.in_frac

    @property
    def mant_width(self):
        return self.mant_frac + 1

    @property
    def shift_min(self):
        """Shift that puts the mantissa at the output scale, for floor(y) =
        ``exp_min``; ``shift_max`` for ``exp_max``."""
        return self.exp_min + self.out_frac - self.mant_frac

    @property
    def shift_max(self):
        return self.exp_max + self.out_frac - self.mant_frac

    @property
    def out_max(self):
        return (1 << self.out_width) - 1


@dataclass(frozen=True)
class DividerConfig:
    """A / B = A * 2^(-log2 B) for integers A (``a_width`` bits, signed or not)
    and B (unsigned, ``b_width`` bits).

    The quotient is a fixed-point number with ``quot_frac`` fractional bits
    (default ``b_width + 12``, so that even A/B_max keeps 12 significant bits),
    signed like A. B = 0 saturates the quotient to the largest magnitude with
    the sign of A (0 if A = 0) and raises ``div_zero``.
    """
    a_width: int = 16
    b_width: int = 12
    a_signed: bool = True
    quot_frac: int = None
    log_frac: int = 16
    table_size: int = 64
    mant_frac: int = 18
    table_kind: str = "minimax"

    def __post_init__(self):
        _check_int("a_width", self.a_width, 2, 34)
        _check_int("b_width", self.b_width, 1, 20)
        if not isinstance(self.a_signed, bool):
            raise TypeError(f"a_signed must be a bool, not {self.a_signed!r}")
        if self.quot_frac is None:
            object.__setattr__(self, "quot_frac", self.b_width + 12)
        _check_int("quot_frac", self.quot_frac, 0, 40)
        if self.quot_width > 62:
            raise ValueError(f"quotient width {self.quot_width} exceeds 62 bits; "
                             f"reduce a_width or quot_frac")
        # the sub-units validate the rest (table_size, log_frac, mant_frac)
        self.log2, self.exp2

    @property
    def log2(self):
        return Log2Config(width=max(2, self.b_width), frac_bits=0, log_frac=self.log_frac,
                          table_size=self.table_size, table_kind=self.table_kind)

    @property
    def exp2(self):
        # -log2 B lies in (-b_width, 0]: floor() needs exponents down to -b_width
        exp_bits = signed_width(-max(2, self.b_width), 0)
        return Exp2Config(in_width=exp_bits + self.log_frac, in_frac=self.log_frac,
                          out_width=self.quot_mag_width, out_frac=self.quot_frac,
                          table_size=self.table_size, mant_frac=self.mant_frac,
                          table_kind=self.table_kind, exp_bound=0)

    @property
    def a_mag_width(self):
        """Bits of |A| (for signed A, |-2^(w-1)| still fits in w bits)."""
        return self.a_width

    @property
    def quot_mag_width(self):
        return self.a_mag_width + self.quot_frac

    @property
    def quot_width(self):
        return self.quot_mag_width + self.a_signed

    @property
    def quot_max(self):
        return (1 << self.quot_mag_width) - 1

    @property
    def product_shift_min(self):
        """Shift of |A| * mantissa to the quotient scale, at the smallest and
        largest exponent."""
        return self.exp2.exp_min + self.quot_frac - self.mant_frac

    @property
    def product_shift_max(self):
        return self.exp2.exp_max + self.quot_frac - self.mant_frac


@dataclass(frozen=True)
class PowerConfig:
    """x^n = 2^(n * log2 x) for x in the :data:`DOT` format and integer n from
    0 to ``max_exponent`` (the specular exponent; 1..128 in the paper's use).

    Inputs x > 1 are taken as 1; 0^n = 0. The exponent n * log2 x is clamped at
    ``-exp_clamp`` where the result is 0 anyway.
    """
    max_exponent: int = 128
    log_frac: int = 16
    table_size: int = 64
    mant_frac: int = 18
    table_kind: str = "minimax"

    def __post_init__(self):
        _check_int("max_exponent", self.max_exponent, 1, 1023)
        self.log2, self.exp2

    @property
    def fmt(self):
        return DOT

    @property
    def n_width(self):
        return self.max_exponent.bit_length()

    @property
    def log2(self):
        return Log2Config(width=DOT.width, frac_bits=DOT.frac_bits, log_frac=self.log_frac,
                          table_size=self.table_size, table_kind=self.table_kind)

    @property
    def exp_clamp(self):
        """|n log2 x| beyond which the result rounds to 0 (a power of two)."""
        return 1 << (DOT.frac_bits + 2).bit_length()

    @property
    def exp2(self):
        exp_bits = signed_width(-self.exp_clamp, 0)
        return Exp2Config(in_width=exp_bits + self.log_frac, in_frac=self.log_frac,
                          out_width=DOT.width, out_frac=DOT.frac_bits,
                          table_size=self.table_size, mant_frac=self.mant_frac,
                          table_kind=self.table_kind, exp_bound=0)

    @property
    def scaled_width(self):
        """Width of n * log2 x before clamping."""
        return self.log2.log_width + self.n_width + 1


# -- light unit (issue 3): formats and LightConfig ---------------------------
#
# The light unit (hdl/light.py) evaluates the paper's Eq. 1 for one normal N:
#   I_c = ambient_c + diffuse_c * max(L.N, 0) + specular_c * max(N.H, 0)^n
# with ambient = Ia*ka, diffuse = Il*kd, specular = Il*ks per channel c: the
# host folds the light's colour into the material coefficients.

__all__ += ["COEF", "DOT_SUM", "NORM_DOT", "COLOR_SUM", "LIGHT_MAX_EXPONENT",
            "LightConfig"]

#: A colour coefficient of the light unit (one channel of Ia*ka, Il*kd or
#: Il*ks), in [0, 2).
COEF = Fixed("coef", signed=False, int_bits=1, frac_bits=15)
#: An exact inner product of two NORMAL vectors (L.N, N.H, N.N): the sum of
#: three 16 x 16-bit products, never rounded. |value| <= 3 * 2^2 = 12.
DOT_SUM = Fixed("dot_sum", signed=True, int_bits=4, frac_bits=2 * NORMAL.frac_bits)
#: An inner product at the input of the normalization's log2 units, rounded
#: from DOT_SUM and clamped to [0, 4): 24 bits, so that the log2's
#: interpolation multiplier fits an 18 x 18 DSP.
NORM_DOT = Fixed("norm_dot", signed=False, int_bits=2, frac_bits=22)
#: The exact sum ambient + diffuse * d + specular * s of one channel
#: (COEF << 15 plus two COEF x DOT products): the guard bits below the 8-bit
#: output, rounded once. Below 2 + 4 + 2 = 8.
COLOR_SUM = Fixed("color_sum", signed=False, int_bits=3,
                  frac_bits=COEF.frac_bits + DOT.frac_bits)
#: The largest specular exponent n the light unit is specified for; the
#: configuration field holds 0..255 (``max_exponent.bit_length()`` bits).
LIGHT_MAX_EXPONENT = 128


def _check_bool(name, value):
    if not isinstance(value, bool):
        raise TypeError(f"{name} must be a bool, not {value!r}")


@dataclass(frozen=True)
class LightConfig:
    """The light unit's parameters, and the configurations of the log-space
    units it embeds.

    ``per_cycle``: twelve multipliers and one normal per cycle, instead of six
    shared over two cycles. ``normalize``: divide the dot products by |N| in
    log space (for interpolated normals). ``tag_width``: bits of the tag
    carried from input to output untouched (0: no tag field).
    ``table_size``, ``log_frac``, ``mant_frac``: the log2 and exp2 precision.
    """
    per_cycle: bool = False
    normalize: bool = False
    tag_width: int = 0
    table_size: int = 64
    log_frac: int = 16
    mant_frac: int = 18

    def __post_init__(self):
        _check_bool("per_cycle", self.per_cycle)
        _check_bool("normalize", self.normalize)
        _check_int("tag_width", self.tag_width, 0, 256)
        # from 13: hdl.power.scale_log splits a log value at bit 17, and
        # needs a bit above it (the plain power unit's log is 5 + log_frac)
        _check_int("log_frac", self.log_frac, 13, 20)
        # the sub-units validate table_size and mant_frac
        self.power, self.norm_log2, self.norm_exp2

    @property
    def n_width(self):
        return self.power.n_width

    @property
    def power(self):
        """The power unit of the specular term, without normalization."""
        return PowerConfig(max_exponent=LIGHT_MAX_EXPONENT, log_frac=self.log_frac,
                           table_size=self.table_size, mant_frac=self.mant_frac)

    @property
    def norm_log2(self):
        """log2 of a NORM_DOT value (L.N, N.H or N.N), for normalization."""
        return Log2Config(width=NORM_DOT.width, frac_bits=NORM_DOT.frac_bits,
                          log_frac=self.log_frac, table_size=self.table_size)

    @property
    def norm_power(self):
        """Scaling and exp2 of the normalized specular term.

        Its input is ``2 log2(N.H) - log2(N.N)`` = 2 log2(N.H / |N|): a log
        value with ``log_frac + 1`` fractional bits, so that halving it is
        exact. (Only ``scale_log`` and ``exp2`` of this config are used.)
        """
        return PowerConfig(max_exponent=LIGHT_MAX_EXPONENT, log_frac=self.log_frac + 1,
                           table_size=self.table_size, mant_frac=self.mant_frac)

    @property
    def norm_exp2(self):
        """2^y of a normalized log value (the diffuse and specular terms) to
        DOT; y in [-exp_clamp, 0] with ``log_frac + 1`` fractional bits."""
        return self.norm_power.exp2

    @property
    def norm_floor(self):
        """The raw lower clamp of a normalized log value, -exp_clamp: below
        it 2^y, and (2^y)^n for every n >= 1, round to 0."""
        return -self.norm_power.exp_clamp << (self.log_frac + 1)

    @property
    def product_width(self):
        """Width of a shared multiplier's operands: signed, so that it takes
        a NORMAL component (signed) and a COEF or DOT value (unsigned)."""
        return max(NORMAL.width, COEF.width + 1, DOT.width + 1)

    @property
    def dot_round_bits(self):
        """DOT_SUM to DOT: the fractional bits rounded off."""
        return DOT_SUM.frac_bits - DOT.frac_bits

    @property
    def norm_round_bits(self):
        """DOT_SUM to NORM_DOT: the fractional bits rounded off."""
        return DOT_SUM.frac_bits - NORM_DOT.frac_bits

    @property
    def out_round_bits(self):
        """COLOR_SUM to INTENSITY: the guard bits rounded off."""
        return COLOR_SUM.frac_bits - INTENSITY.frac_bits



# -- triangle setup, rasterizer, depth buffer (issue 4) ----------------------
#
# Triangles come in with screen vertices in fixed point (subpixel_bits
# fractional bits, 0 for whole pixels); the rasterizer emits the pixels
# whose centres (x + 0.5, y + 0.5) the top-left rule gives them, with
# depth and three attributes interpolated at the centre. Edges are walked
# exactly (an integer DDA with an error term, the Bresenham form), so shared
# edges are watertight and the coverage is that of exact edge functions.
# Depth and attributes use plane equations, a(x, y) = a0 + Gx (x - x0) +
# Gy (y - y0), whose gradients N / area take the reciprocal of the area from
# the log-space divider; they are accumulated modulo 2^interp.width (see
# RasterConfig.interp). docs/raster.md has the derivations and ranges.

__all__ += ["SCREEN", "FRAME_XY", "READOUT_XY", "TILE_XY", "ATTR", "MAX_SUBPIXEL_BITS", "screen_format",
            "tile_format", "largest_frame_side", "RASTER_ATTRS", "RASTER_CHANNELS", "RASTER_LANES", "RasterConfig",
            "DepthConfig", "MAX_VIEWPORT"]

#: The most fractional bits a vertex position may have
#: (:attr:`RasterConfig.subpixel_bits`); Direct3D 10 and later ask for 8.
MAX_SUBPIXEL_BITS = 8


def screen_format(subpixel_bits=0):
    """A vertex coordinate, -2048..2048 - 2^-subpixel_bits pixels (x grows
    right, y down), with ``subpixel_bits`` fractional bits."""
    return Fixed("screen", signed=True, int_bits=11, frac_bits=subpixel_bits)


def largest_frame_side(subpixel_bits=0):
    """The widest (and tallest) frame whose every pixel a triangle can
    cover with ``subpixel_bits`` fractional bits: column c's centre,
    (2c + 1) / 2 pixels, must lie strictly left of the largest vertex x
    (a centre on a right edge is not covered), and the frame is at most
    :data:`MAX_VIEWPORT`. 2047 with 0 or 1 bits (a vertex reaches 2047 or
    2047.5, not past pixel 2047's centre), 2048 with 2 or more."""
    screen = screen_format(subpixel_bits)
    last_column = ((2 * screen.raw_max - 1) // screen.one - 1) // 2
    return min(last_column + 1, MAX_VIEWPORT)


def tile_format(subpixel_bits=0):
    """A vertex coordinate in the set-up: the screen format less the tile's
    origin (:data:`FRAME_XY`, whole pixels), -4095..2048 pixels. Exact edge
    functions and the plane equations do not change under a translation by
    whole pixels, so a pixel's coverage and values are those of the whole
    frame whichever tile it is drawn in."""
    return Fixed("tile_xy", signed=True, int_bits=12, frac_bits=subpixel_bits)


#: A vertex coordinate in whole pixels (the format with no subpixel bits).
SCREEN = screen_format(0)
#: A pixel of the frame, 0..2047: the tile origin (the CLEAR command's) and
#: the coordinates of the module's fragments and read-out.
FRAME_XY = Fixed("frame_xy", signed=False, int_bits=11, frac_bits=0)
#: A read-out pixel's frame coordinates, 0..4094: the tile's origin
#: (FRAME_XY) plus the pixel's place in the buffers (0..MAX_VIEWPORT - 1).
#: An edge tile's pixels past the frame keep their coordinates, so none
#: wraps onto the frame's first columns or rows; the host drops them.
READOUT_XY = Fixed("readout_xy", signed=False, int_bits=12, frac_bits=0)
#: A set-up coordinate in whole pixels (:func:`tile_format` with no subpixel
#: bits): also the range of a pixel row or column before clipping.
TILE_XY = tile_format(0)
#: A generic vertex attribute, an integer: an RGB intensity 0..255
#: (Gouraud), a NORMAL component (Phong) or 0 (flat). Depth is SCREEN_DEPTH.
ATTR = Fixed("attr", signed=True, int_bits=15, frac_bits=0)
#: Attributes per vertex and interpolated channels (depth first).
RASTER_ATTRS = 3
RASTER_CHANNELS = 1 + RASTER_ATTRS
#: The set-up takes a triangle every RASTER_LANES cycles, one lane a cycle
#: through one divider and one set of multipliers: lane 2c + a computes
#: channel c's gradient along axis a (x, y); on the divider, lane 0 takes
#: the area's reciprocal, lanes 1..3 each edge's dx / dy, lanes 4..6 each
#: edge's start.
RASTER_LANES = 8


#: The largest viewport side, in pixels: a tile's buffers, or a whole frame
#: (whose pixels FRAME_XY numbers).
MAX_VIEWPORT = FRAME_XY.raw_max + 1


class _Viewport:
    """``width`` x ``height`` pixels, 1..MAX_VIEWPORT each, and the widths
    of a pixel's coordinates (shared by the rasterizer's and the depth
    unit's configurations)."""

    def _check_viewport(self):
        _check_int("width", self.width, 1, MAX_VIEWPORT)
        _check_int("height", self.height, 1, MAX_VIEWPORT)

    @property
    def x_width(self):
        return unsigned_width(self.width - 1)

    @property
    def y_width(self):
        return unsigned_width(self.height - 1)


@dataclass(frozen=True)
class RasterConfig(_Viewport):
    """The rasterizer's parameters (viewport, tag, interpolation precision)
    and every width derived from them.

    ``width`` x ``height``: the viewport, 1..2048 each; pixels outside it are
    never emitted. ``tag_width``: bits of the per-triangle tag copied to each
    of its fragments. ``attr_frac``: fractional bits of the interpolators.
    ``subpixel_bits``: fractional bits of the vertex positions, 0 (whole
    pixels) to :data:`MAX_SUBPIXEL_BITS`.
    ``table_size``, ``log_frac``, ``mant_frac``: the precision of the two
    log-space dividers of the set-up.
    """
    width: int = 64
    height: int = 64
    tag_width: int = 8
    attr_frac: int = 16
    #: 64-entry tables are logic; 128 or more go to block RAM, whose output
    #: delay feeds the divider's interpolation multiplier directly and
    #: limits the clock (docs/raster.md).
    table_size: int = 64
    log_frac: int = 16
    mant_frac: int = 18
    subpixel_bits: int = 0

    #: The area's magnitude is normalized to this many bits (leading one on
    #: top) before its reciprocal is taken.
    AREA_NORM_BITS = 20
    #: The reciprocal R ~ 2^(RECIP_SCALE + RECIP_QUOT_FRAC) / area_n:
    #: :attr:`recip_dividend` / area_n from the divider with
    #: RECIP_QUOT_FRAC fractional bits, held in RECIP_WIDTH bits (a quotient
    #: of 2^18 or more is halved).
    RECIP_SCALE = 23
    RECIP_QUOT_FRAC = 14
    RECIP_WIDTH = 18
    #: The dividend's offset below 2^23 per divider precision (table_size,
    #: log_frac, mant_frac), chosen among the offsets searched for the
    #: smallest largest |relative error| of R over every area: with 64-entry
    #: tables the error is otherwise mostly positive (docs/raster.md, "Set-up:
    #: depth and attributes"). A precision not listed divides 2^23 itself.
    RECIP_OFFSETS = {(64, 16, 18): 82}

    def __post_init__(self):
        self._check_viewport()
        _check_int("tag_width", self.tag_width, 1, 64)
        _check_int("attr_frac", self.attr_frac, 8, 16)
        _check_int("subpixel_bits", self.subpixel_bits, 0, MAX_SUBPIXEL_BITS)
        # the divider validates table_size, log_frac and mant_frac
        self.divider

    # -- fragment fields

    @property
    def row_width(self):
        """A row number or bound, 0..height."""
        return unsigned_width(self.height)

    @property
    def column_width(self):
        """A span bound, 0..width."""
        return unsigned_width(self.width)

    # -- vertex positions and edges

    @property
    def screen(self):
        """A vertex coordinate of the triangle stream."""
        return screen_format(self.subpixel_bits)

    @property
    def tile_xy(self):
        """A vertex coordinate in the set-up, in the tile's coordinates."""
        return tile_format(self.subpixel_bits)

    @property
    def subpixel_one(self):
        """One pixel in the units of a vertex coordinate, P = 2^subpixel_bits."""
        return 1 << self.subpixel_bits

    @property
    def centre_columns(self):
        """``(first, last)``: the x of the centres of columns 0 and
        width - 1 in vertex units, floored (P/2 and (2 width - 1) P / 2;
        0 and width - 1 with whole pixels, where x <= 0 and x > width - 1
        are the same tests). A triangle whose vertices are all at or left of
        the first, or all right of the last, has no centre inside nor on a
        left edge."""
        one = self.subpixel_one
        return one >> 1, ((2 * self.width - 1) * one) >> 1

    @property
    def span(self):
        """The largest |dx| or |dy| of an edge, in vertex units."""
        return self.screen.raw_max - self.screen.raw_min

    @property
    def skip_width(self):
        """Rows an edge skips above the viewport: fewer than its dy / P."""
        return unsigned_width(self.span >> self.subpixel_bits)

    @property
    def edge_term(self):
        """An edge's error term, its increment per row (dx mod dy) and its
        denominator (dy): 0..span, in units of 1 / dy pixel."""
        return Fixed("edge_term", signed=False, int_bits=unsigned_width(self.span), frac_bits=0)

    @property
    def edge_step(self):
        """An edge's whole pixels per row, floor(dx / dy): -4096..4095. An
        edge of more than one row has a dy above a pixel, so |dx / dy| <
        4096 at any subpixel precision; an edge of one row is never
        stepped within its triangle, and is given step 0."""
        return Fixed("edge_step", signed=True, int_bits=12, frac_bits=0)

    @property
    def edge_x(self):
        """An edge's pixel column: the first covered pixel of a left edge,
        the first uncovered one of a right edge, before clipping to the
        viewport, in the tile's coordinates: -4095..2048 on the edge's rows;
        the extra bits hold one step beyond them."""
        return Fixed("edge_x", signed=True, int_bits=13, frac_bits=0)

    # -- set-up arithmetic

    @property
    def delta_width(self):
        """A coordinate difference, -span..span."""
        return signed_width(-self.span, self.span)

    @property
    def area_width(self):
        """Twice the signed area, dx1 dy2 - dx2 dy1."""
        area_max = 2 * self.span * self.span
        return signed_width(-area_max, area_max)

    @property
    def channel_delta_width(self):
        """A difference of two channel values (depth or attribute)."""
        span = max(SCREEN_DEPTH.raw_max - SCREEN_DEPTH.raw_min, ATTR.raw_max - ATTR.raw_min)
        return signed_width(-span, span)

    @property
    def channel_width(self):
        """A channel value, signed: depth (unsigned 16) or an attribute."""
        return signed_width(min(SCREEN_DEPTH.raw_min, ATTR.raw_min),
                            max(SCREEN_DEPTH.raw_max, ATTR.raw_max))

    @property
    def numer_width(self):
        """A gradient's numerator, e.g. da1 dy2 - da2 dy1."""
        span = (1 << (self.channel_delta_width - 1)) - 1
        return signed_width(-2 * span * self.span, 2 * span * self.span)

    @property
    def recip_dividend(self):
        """The reciprocal's dividend, 2^23 less :attr:`RECIP_OFFSETS`' entry
        for this divider precision: with an offset, no area's reciprocal is
        exact, not even a power of two's."""
        offset = self.RECIP_OFFSETS.get((self.table_size, self.log_frac, self.mant_frac), 0)
        return (1 << self.RECIP_SCALE) - offset

    @property
    def start_factor_width(self):
        """A factor of a gradient in twice a channel's start value (the
        distance, doubled, in vertex units, from its anchor to the centre of
        column 0 or of the first visible row): P - x_lo - x_hi or
        (2 y_start + 1) P - y_lo - y_hi, signed, in the tile's coordinates,
        where a vertex lies in -4095 P..2048 P - 1. The y factor is below
        2P when y_start > 0 (the anchor's rows are then at or below the
        first), so both lie in P - 2 x_max..P - 2 x_min."""
        one = self.subpixel_one
        lowest = self.screen.raw_min - FRAME_XY.raw_max * one
        return signed_width(one - 2 * self.screen.raw_max, one - 2 * lowest)

    @property
    def edge_dividend_max(self):
        """The largest |m| of an edge's start, m = floor((T dx + (2 xf - P)
        dy - 1) / 2P): the first visible row's centre lies on the edge, T
        < 2 dy (doubled vertex units), and 0 <= xf < P, so |m| < dy |dx| / P
        + dy / 2 + 1 (docs/raster.md, "Set-up: edges")."""
        return self.span * self.span // self.subpixel_one + self.span // 2 + 1

    @property
    def divider(self):
        """The set-up's one divider, shared by the lanes: about 2^23 / area_n
        (the reciprocal, :attr:`recip_dividend`), |dx| / dy and |m| / dy (an
        edge's step and start, |m| up to :attr:`edge_dividend_max`: 2^24
        without subpixel bits), unsigned, 14 fractional bits (the signs are
        applied outside)."""
        a_width = max(unsigned_width(self.edge_dividend_max), self.RECIP_SCALE)
        return DividerConfig(a_width=a_width, b_width=self.AREA_NORM_BITS, a_signed=False,
                             quot_frac=self.RECIP_QUOT_FRAC, log_frac=self.log_frac,
                             table_size=self.table_size, mant_frac=self.mant_frac)

    @property
    def grad_shift_base(self):
        """Right shift of numerator * reciprocal to a gradient with
        ``attr_frac`` fractional bits, before the area's normalization shift
        sA (-20..area_width - 21) is added: 23 + 14 - attr_frac."""
        return self.RECIP_SCALE + self.RECIP_QUOT_FRAC - self.attr_frac

    @property
    def grad_shift_min(self):
        return self.grad_shift_base - self.AREA_NORM_BITS

    @property
    def grad_shift_max(self):
        return self.grad_shift_base + self.area_width - 1 - self.AREA_NORM_BITS

    @property
    def interp(self):
        """An interpolated value (and a gradient, per pixel), ``attr_frac``
        fractional bits. The set-up and the walker compute modulo
        2^interp.width: the true value at a covered pixel lies within the
        channel's range (the vertices' convex hull) plus the gradient error,
        so it is recovered exactly, while the extrapolated intermediates
        (the value at column 0, a gradient of a sliver) may wrap."""
        return Fixed("interp", signed=True, int_bits=self.channel_width, frac_bits=self.attr_frac)


@dataclass(frozen=True)
class DepthConfig(_Viewport):
    """The depth unit's buffers: ``width`` x ``height`` pixels (1..1024
    each), depth cleared to the farthest value, colour to ``clear_rgb``
    (0xRRGGBB), and a ``count_width``-bit counter of written fragments."""
    width: int = 64
    height: int = 64
    clear_rgb: int = 0
    count_width: int = 32

    def __post_init__(self):
        self._check_viewport()
        _check_int("clear_rgb", self.clear_rgb, 0, (1 << 24) - 1)
        _check_int("count_width", self.count_width, 1, 64)

    @property
    def size(self):
        return self.width * self.height

    @property
    def addr_width(self):
        return unsigned_width(self.size - 1)

    @property
    def clear_depth(self):
        """The farthest depth: with the strict less-than test, nothing at
        this depth is ever written after a clear."""
        return SCREEN_DEPTH.raw_max


# -- shading modes --------------------------------------------------------------

#: The shading modes by number (a triangle command's ``mode`` field), as the
#: CLI spells them: :class:`hshade.hdl.layouts.Mode` and
#: :mod:`hshade.model.vertex` are numbered from it.
MODE_NAMES = {0: "flat", 1: "gouraud", 2: "phong", 3: "htest", 4: "adaptive"}

#: The same, by name.
MODE_NUMBERS = {name: number for number, name in MODE_NAMES.items()}

#: Light passes a polygon of each mode needs in the vertex stage: the face
#: normal (flat), none (Phong), the three vertex normals (Gouraud, and the
#: H-test, whose passes are also its Gouraud intensities), and for the
#: adaptive test those three and the centroid normal, which a triangle
#: command of that mode carries in its ``face`` field.
MODE_PASSES = {0: 1, 1: 3, 2: 0, 3: 3, 4: 4}

#: The adaptive test's E: a polygon goes Phong when its centroid's lit
#: colour differs from the mean of its vertices' (what Gouraud shades there)
#: by more than this many LSB in a channel (docs/quality.md, "The adaptive
#: test"). The RTL compares |3 c - sum| with 3 E, so E is a whole number of
#: thirds of an LSB. The bound from the quality target alone is 2: a Gouraud
#: polygon whose error peaks at its centroid at E has an RMS error of about
#: 0.775 E over its pixels, and 42 dB against all-Phong is an RMS error of
#: 2.02 LSB, so E = 2 holds it with every polygon at its limit; measured,
#: that sends up to 75 % of the polygons to Phong. 19/3 is the smallest E,
#: in thirds, that keeps to 1/3 of the polygons Phong on ``sphere`` and
#: ``torus`` at n = 8, 32 and 128, the meshes it was tuned on; the others
#: are measured apart.
DIFFUSE_LIMIT = Fraction(19, 3)

#: The bound from the quality target alone (above), which the quality
#: report measures beside the tuned E.
DIFFUSE_LIMIT_BOUND = 2


def diffuse_limit_thirds(value):
    """The adaptive test's E as the RTL compares it, in thirds of an LSB
    (an int, 3 E), after :func:`check_diffuse_limit`."""
    check_diffuse_limit(value)
    return int(Fraction(value) * 3)


def check_diffuse_limit(value):
    """Raise a one-line error unless ``value`` is an E the test can
    compare with: a whole number of thirds of an LSB (an int or a
    :class:`~fractions.Fraction`, such as ``Fraction(19, 3)``) from 0 to 255."""
    if isinstance(value, bool) or not isinstance(value, (int, Fraction)):
        raise TypeError(f"diffuse_limit must be an int or a Fraction of thirds, not {value!r}")
    if (Fraction(value) * 3).denominator != 1:
        raise ValueError(f"diffuse_limit must be a whole number of thirds of an LSB, not {value}")
    if not 0 <= value <= INTENSITY.raw_max:
        raise ValueError(f"diffuse_limit must be from 0 to {INTENSITY.raw_max}, not {value}")


__all__ += ["MODE_NAMES", "MODE_NUMBERS", "MODE_PASSES", "DIFFUSE_LIMIT", "DIFFUSE_LIMIT_BOUND",
            "check_diffuse_limit", "diffuse_limit_thirds"]


# -- commands -------------------------------------------------------------------

#: Command op codes by name (a command's ``op`` field):
#: :class:`hshade.hdl.shader.Op` and :mod:`hshade.model.shader` are
#: numbered from it.
OP_CODES = {"config": 0, "triangle": 1, "clear": 2, "read_out": 3}

#: Polygon ids (a fragment's ``poly``) wrap at this many bits.
POLY_ID_WIDTH = 16

__all__ += ["OP_CODES", "POLY_ID_WIDTH"]


# -- the module's rate and area -------------------------------------------------

#: ``pixel_interval``: cycles per pixel at steady state, the pixel light
#: unit's initiation interval (2: six multipliers shared over two cycles;
#: 1: twelve, one normal a cycle).
PIXEL_INTERVALS = (1, 2)

#: ``light_units``: 2, one for the vertex stage and one for the pixels;
#: 1, one time-shared by both (the paper's form).
LIGHT_UNITS = (1, 2)

#: The default build's: a pixel every two cycles, two light units (the
#: module's, the AXI4-Stream core's and the model's defaults).
DEFAULT_PIXEL_INTERVAL = 2
DEFAULT_LIGHT_UNITS = 2


def check_build(pixel_interval, light_units):
    """Raise a one-line ``ValueError`` naming a ``pixel_interval`` or
    ``light_units`` that no build has."""
    for name, value, choices in (("pixel_interval", pixel_interval, PIXEL_INTERVALS),
                                 ("light_units", light_units, LIGHT_UNITS)):
        if isinstance(value, bool) or value not in choices:
            raise ValueError(f"{name} must be {' or '.join(map(str, choices))}, not {value!r}")


__all__ += ["PIXEL_INTERVALS", "LIGHT_UNITS", "DEFAULT_PIXEL_INTERVAL", "DEFAULT_LIGHT_UNITS",
            "check_build"]
