"""The log-space units' configurations: log2, exp2, the divider and the
power unit.

Each unit's configuration is validated here, once, and derives every width
that the RTL and the model need.
"""

from dataclasses import dataclass

from .fixed import DOT, _check_int, _check_pow2, signed_width
from .tables import exp2_table, log2_table


__all__ = ["Log2Config", "Exp2Config", "DividerConfig", "PowerConfig"]


TABLE_KINDS = ("minimax", "mitchell")


def _check_table_kind(kind):
    if kind not in TABLE_KINDS:
        raise ValueError(f"table_kind must be one of {TABLE_KINDS}, not {kind!r}")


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
        _check_table_kind(self.table_kind)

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
        _check_table_kind(self.table_kind)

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
