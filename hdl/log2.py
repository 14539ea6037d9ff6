"""Log2 converter: fixed-point in, fixed-point log2 out."""

from amaranth.hdl import Mux, Const, signed, unsigned

from ..formats import Log2Config
from .arith import leading_one, product_parts, round_shift_right, sum_parts
from .pipeline import StreamPipeline


__all__ = ["LOG2_LATENCY", "log2_datapath", "Log2Unit"]

#: Pipeline steps of :func:`log2_datapath`.
LOG2_LATENCY = 5


def log2_datapath(cfg, stage, x, *, name="log2", over=None, under=None):
    """log2 of ``x``, ``LOG2_LATENCY`` steps later: ``(value, zero)``.

    ``over`` and ``under`` (one bit each, beside ``x``; both or neither)
    make ``x`` a clamped input: above the range, the largest input
    ``2**width - 1``; below it (``under`` first), 0. The leading one and
    the shift see ``x``'s bits and the clamp is applied after them (the
    table read, the remainder, the exponent and the zero flag), so that a
    caller can register a sum's bits and its two limit flags with no
    multiplexer in front of the register.

    1. leading-one detection e;
    2. normalization (the mantissa below the leading one) and the table
       read at the mantissa's top bits;
    3. slope times the remaining mantissa bits;
    4. base plus the rounded product;
    5. that rounded off the guard bits, plus ``e - frac_bits`` as the integer
       part. log2(0) gives ``zero`` and the value ``cfg.log_zero``.

    Steps 4 and 5 are apart so that no two carry chains are in series;
    the shift is in step 2, not after the detector in step 1, where the two
    were 10.1 ns on an ECP5 (24 bits, the normalized light unit).
    """
    table = cfg.table
    # 1
    e1 = stage.reg(leading_one(x), name=f"{name}_exp1", shape=range(cfg.width))
    x1 = stage.reg(x, name=f"{name}_x1")
    clamped = over is not None
    zero = (x == 0) if not clamped else under | (~over & (x == 0))
    zero1 = stage.reg(zero, name=f"{name}_zero1")
    # 2 (the largest input: the leading one on top, the mantissa all ones)
    shift = (cfg.width - 1 - e1)[:max(1, (cfg.width - 1).bit_length())]
    mant = (x1 << shift)[:cfg.mant_bits]
    index, rem, e = mant[cfg.rem_bits:], mant[:cfg.rem_bits], e1
    if clamped:
        over1 = stage.reg(over, name=f"{name}_over1")
        ones = (1 << cfg.mant_bits) - 1
        index = Mux(over1, ones >> cfg.rem_bits, index)
        rem = Mux(over1, ones & ((1 << cfg.rem_bits) - 1), rem)
        e = Mux(over1, cfg.width - 1, e)
    word = stage.lookup(table.words(), table.word_width, index, name=f"{name}_table")
    base2, slope2 = word[:table.base_width], word[table.base_width:]
    rem2 = stage.reg(rem if cfg.rem_bits else Const(0, 1), name=f"{name}_rem2",
                     shape=unsigned(max(1, cfg.rem_bits)))
    e2 = stage.reg(e, name=f"{name}_exp2", shape=range(cfg.width))
    zero2 = stage.reg(zero1, name=f"{name}_zero2")
    # 3
    prod3 = product_parts(stage, slope2, rem2, name=f"{name}_prod3")
    base3 = stage.reg(base2, name=f"{name}_base3")
    e3 = stage.reg(e2, name=f"{name}_exp3")
    zero3 = stage.reg(zero2, name=f"{name}_zero3")
    # 4: base + round(prod >> rem_bits), as one sum (base is a multiple of
    # 2^rem_bits there, so the rounding is the same)
    frac4 = stage.reg(round_shift_right(sum_parts(prod3, base3 << cfg.rem_bits), cfg.rem_bits),
                      name=f"{name}_frac4")
    e4 = stage.reg(e3, name=f"{name}_exp4")
    zero4 = stage.reg(zero3, name=f"{name}_zero4")
    # 5
    value = ((e4 - cfg.frac_bits) << cfg.log_frac) + round_shift_right(frac4, cfg.guard_bits)
    value5 = stage.reg(Mux(zero4, cfg.log_zero, value), name=f"{name}_value",
                       shape=signed(cfg.log_width))
    return value5, stage.reg(zero4, name=f"{name}_zero")


class Log2Unit(StreamPipeline):
    """Fixed-point log2, one result per cycle.

    Parameters (keyword-only; see :class:`hshade.formats.Log2Config`)
    ----------
    width, frac_bits : input format, unsigned
    log_frac : fractional bits of the result
    table_size : intervals of the mantissa table (a power of two)
    guard_bits : extra fractional bits of the table

    Members
    -------
    i : In(stream.Signature(unsigned(width)))
    o : Out(stream.Signature(StructLayout({"value": signed(log_width), "zero": 1})))
    """
    def __init__(self, **params):
        self.cfg = Log2Config(**params)
        super().__init__(unsigned(self.cfg.width), self.out_layout(self.cfg))

    @staticmethod
    def out_layout(cfg):
        from amaranth.lib.data import StructLayout
        return StructLayout({"value": signed(cfg.log_width), "zero": 1})

    @property
    def latency(self):
        return LOG2_LATENCY

    def datapath(self, stage, x):
        value, zero = log2_datapath(self.cfg, stage, x)
        return {"value": value, "zero": zero}
