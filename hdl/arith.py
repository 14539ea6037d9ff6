"""Combinational arithmetic shared by the log-space units.

Each function here has a twin of the same name in :mod:`hshade.model.arith`
that computes the same integers with NumPy.
"""

from amaranth.hdl import Value, Mux


__all__ = ["leading_one", "round_shift_right", "shift_amounts", "shift_round"]


def leading_one(x):
    """Position of the most significant set bit of ``x`` (0 for ``x == 0``)."""
    x = Value.cast(x)
    pos = 0
    for i in range(1, x.shape().width):
        pos = Mux(x[i], i, pos)
    return Value.cast(pos)


def round_shift_right(value, bits):
    """``floor(value / 2**bits + 1/2)``, for a constant ``bits``."""
    if bits == 0:
        return Value.cast(value)
    return (value + (1 << (bits - 1))) >> bits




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

    The barrel shift is registered (one pipeline step of ``stage``); the
    rounding and saturation after it are combinational, for the caller to
    register. Returns ``(result, overflow)``. A right shift by k rounds as
    ``((2 * value >> k) + 1) >> 1``, so the adder is only as wide as the
    shifted value, not the shifter's span.
    """
    value = Value.cast(value)
    shifted = stage.reg(((value << 1) >> right) << left, name=f"{name}_shifted")
    result = (shifted + 1) >> 1
    out_max = (1 << out_width) - 1
    overflow = result > out_max
    return Mux(overflow, out_max, result[:out_width]), overflow
