"""The light unit's formats and :class:`LightConfig`.

The light unit (hdl/light.py) evaluates the paper's Eq. 1 for one normal N::

    I_c = ambient_c + diffuse_c * max(L.N, 0) + specular_c * max(N.H, 0)^n

with ambient = Ia*ka, diffuse = Il*kd, specular = Il*ks per channel c: the
host folds the light's colour into the material coefficients.
"""

from dataclasses import dataclass

from .fixed import DOT, INTENSITY, NORMAL, Fixed, _check_int
from .arith import Log2Config, PowerConfig


__all__ = ["COEF", "DOT_SUM", "NORM_DOT", "COLOR_SUM", "LIGHT_MAX_EXPONENT",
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
