"""Combinational arithmetic shared by the log-space units.

Each function here has a twin of the same name in :mod:`hshade.model.arith`
that computes the same integers with NumPy.
"""

from amaranth.hdl import Value, Mux


__all__ = ["LOGIC_PRODUCT_WIDTH", "leading_one", "product_parts", "product_split", "sum_parts",
           "round_shift_right", "floor_at_min", "shift_amounts", "shift_round"]

#: A product with an operand narrower than this is built from logic, not a
#: DSP block (``sim/synth.py`` maps it so): the log2 and exp2 interpolations
#: and the n * log2 x scaling, so that the whole module fits the 28 DSP
#: blocks of an ECP5-25.
LOGIC_PRODUCT_WIDTH = 12


def leading_one(x):
    """Position of the most significant set bit of ``x`` (0 for ``x == 0``)."""
    x = Value.cast(x)
    pos = 0
    for i in range(1, x.shape().width):
        pos = Mux(x[i], i, pos)
    return Value.cast(pos)


def product_split(a_width, b_width):
    """How :func:`product_parts` builds an ``a_width`` x ``b_width``
    product: ``None`` for one multiplier, else the width of the low half of
    the narrower operand, which is split."""
    if min(a_width, b_width) >= LOGIC_PRODUCT_WIDTH or min(a_width, b_width) < 6:
        return None
    return min(a_width, b_width) // 2


def product_parts(stage, a, b, *, name):
    """``a * b`` as registered parts ``[(part, shift), ...]`` whose shifted
    sum (:func:`sum_parts`, in the caller's next step) is the product.

    A product with both operands at least :data:`LOGIC_PRODUCT_WIDTH` wide is
    one part, a DSP block. A narrower one is built from logic, where its
    depth grows with the narrower operand (the one a Booth tree encodes), so
    that operand is split in halves (:func:`product_split`): two shallow
    trees, their sum a step later. The split operand must be unsigned.
    """
    a, b = Value.cast(a), Value.cast(b)
    half = product_split(len(a), len(b))
    if half is None:
        return [(stage.product(a, b, name=name), 0)]
    wide, narrow = (a, b) if len(b) <= len(a) else (b, a)
    assert not narrow.shape().signed, "the split operand must be unsigned"
    return [(stage.reg(wide * narrow[:half], name=f"{name}_lo"), 0),
            (stage.reg(wide * narrow[half:], name=f"{name}_hi"), half)]


def sum_parts(parts, base=None):
    """The sum of :func:`product_parts`' parts (plus ``base``)."""
    total = base
    for part, shift in parts:
        term = part << shift if shift else part
        total = term if total is None else total + term
    return total


def round_shift_right(value, bits):
    """``floor(value / 2**bits + 1/2)``, for a constant ``bits``."""
    if bits == 0:
        return Value.cast(value)
    return (value + (1 << (bits - 1))) >> bits


def floor_at_min(value, width):
    """``max(value, -2**(width - 1))`` as a ``signed(width)`` value, for a
    signed ``value`` below ``2**(width - 1)``.

    Whether the bits from ``width - 1`` up are all equal (a sign extension)
    decides, not a comparison: the value comes out of an adder, and a
    comparison with a constant would be a second carry chain after it.
    """
    value = Value.cast(value)
    assert value.shape().signed, "floor_at_min takes a signed value"
    if len(value) <= width:
        return value
    top = value[width - 1:]
    in_range = top.all() | ~top.any()
    return Mux(in_range, value[:width].as_signed(), -(1 << (width - 1)))


def shift_amounts(shift, *, shift_min, shift_max):
    """Split a signed ``shift`` in ``shift_min..shift_max`` into unsigned
    ``(right, left)`` amounts, one of them 0, for :func:`shift_round`.

    Callers register these a step ahead of the shift, so that the negation
    does not sit in front of the barrel shifter.
    """
    shift = Value.cast(shift)
    right = Mux(shift < 0, -shift, 0)[:max(1, (-min(shift_min, 0)).bit_length())]
    left = Mux(shift > 0, shift, 0)[:max(1, max(shift_max, 0).bit_length())]
    return right, left


def shift_round(stage, value, right, left, *, out_width, name):
    """``floor(value * 2**(left - right) + 1/2)`` saturated to ``out_width``
    bits, for unsigned ``value`` and amounts from :func:`shift_amounts`.

    The barrel shift is registered (one pipeline step of ``stage``, the
    register ``{name}_shifted``); the rounding and saturation after it are
    combinational, for the caller to register. Returns ``(result,
    overflow)``. A right shift by k rounds as ``((2 * value >> k) + 1) >>
    1``, so the adder is only as wide as the shifted value, not the
    shifter's span.
    """
    value = Value.cast(value)
    shifted = stage.reg(((value << 1) >> right) << left, name=f"{name}_shifted")
    result = (shifted + 1) >> 1
    out_max = (1 << out_width) - 1
    overflow = result > out_max
    return Mux(overflow, out_max, result[:out_width]), overflow
