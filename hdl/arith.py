"""Combinational arithmetic and the generic bit-level helpers, in one
place: every block imports them from here, never from another block.

The number functions (:func:`leading_one`, :func:`round_shift_right`,
:func:`floor_at_min`, :func:`shift_round`) have a twin of the same name in
:mod:`hshade.model.arith` that computes the same integers with NumPy. The
product builders (:func:`product_parts` for a DSP block or a split Booth
tree; :func:`mul_terms`, :func:`sum_mod` and :func:`groups` for a product
in shift-and-add logic) are structure only: the model's twin is ``*``.
"""

from amaranth.hdl import Cat, Const, Value, Mux


__all__ = ["LOGIC_PRODUCT_WIDTH", "leading_one", "product_parts", "product_split", "sum_parts",
           "mul_terms", "sum_mod", "groups",
           "round_shift_right", "floor_at_min", "shift_amounts", "shift_round"]

#: A product with an operand narrower than this is built from logic, not a
#: DSP block (``sim/flow/synth.py`` maps it so): the log2 and exp2 interpolations
#: and the n * log2 x scaling, so that the whole module fits the 28 DSP
#: blocks of an ECP5-25.
LOGIC_PRODUCT_WIDTH = 12


def leading_one(x):
    """Position of the most significant set bit of ``x`` (0 for ``x == 0``),
    as a tree of depth log2(width): each node picks its upper half's
    position if that half has a set bit, else its lower half's, so the
    logic depth grows with the log of the width, not with the width as a
    chain of multiplexers' would. ``x`` is padded with zeros to a power of
    two."""
    x = Value.cast(x)
    width = 1 << max(1, (x.shape().width - 1).bit_length())
    x = x.as_unsigned()[:width] if x.shape().width >= width else Cat(x, Const(0, width - len(x)))

    def node(v):
        n = len(v)
        if n == 1:
            return Const(0, 1), v[0]
        lo_pos, lo_any = node(v[:n // 2])
        hi_pos, hi_any = node(v[n // 2:])
        bits = (n // 2 - 1).bit_length()
        pos = Mux(hi_any, Cat(hi_pos[:bits], Const(1, 1)), Cat(lo_pos[:bits], Const(0, 1)))
        return pos, lo_any | hi_any
    return node(x)[0]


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


def mul_terms(a, b, width, *, a_signed):
    """The partial products of ``a * b`` modulo 2^width, for a multiplier in
    logic (shift and add, no DSP block): ``a`` narrow (signed or not),
    ``b`` wide (only its low ``width`` bits matter)."""
    a, b = Value.cast(a), Value.cast(b)[:width]
    n = a.shape().width
    terms = []
    for k in range(n):
        term = Mux(a[k], (b << k)[:width], 0)
        if a_signed and k == n - 1:
            term = (-term)[:width]           # the sign bit weighs -2^(n-1)
        terms.append(term)
    return terms


def sum_mod(terms, width):
    """A balanced adder tree, modulo 2^width."""
    terms = [Value.cast(t) for t in terms] or [Const(0, width)]
    while len(terms) > 1:
        terms = [(terms[k] + terms[k + 1])[:width] if k + 1 < len(terms) else terms[k]
                 for k in range(0, len(terms), 2)]
    return terms[0][:width]


def groups(terms, size):
    """``terms`` in runs of ``size``."""
    return [terms[k:k + size] for k in range(0, len(terms), size)]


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
