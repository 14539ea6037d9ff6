"""Combinational arithmetic shared by the log-space units.

Each function here has a twin of the same name in :mod:`hshade.model.arith`
that computes the same integers with NumPy.
"""

from amaranth.hdl import Value, Mux


__all__ = ["leading_one", "round_shift_right", "shift_round"]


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




def shift_round(value, shift, *, shift_min, shift_max, out_width):
    """``floor(value * 2**shift + 1/2)`` saturated to ``out_width`` bits.

    ``value`` is unsigned and ``shift`` a signed Value in
    ``shift_min..shift_max``. Returns ``(result, overflow)``.
    """
    value = Value.cast(value)
    span = shift_max - shift_min
    # left by shift - shift_min (never negative), then a fixed rounded right
    # shift by -shift_min: one barrel shifter, no sign case
    offset = (shift - shift_min).as_unsigned()[:max(1, span.bit_length())]
    wide = (value << offset)[:value.shape().width + span]
    if shift_min < 0:
        scaled = round_shift_right(wide, -shift_min)
    else:
        scaled = wide << shift_min
    out_max = (1 << out_width) - 1
    overflow = scaled > out_max
    return Mux(overflow, out_max, scaled[:out_width]), overflow
