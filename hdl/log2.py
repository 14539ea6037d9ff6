"""Log2 converter: fixed-point in, fixed-point log2 out."""

from functools import lru_cache, partial

from amaranth.hdl import Mux, Const, signed, unsigned

from ..formats import Log2Config
from .arith import leading_one, product_parts, round_shift_right, sum_parts
from .pipeline import StreamPipeline, latency_of


__all__ = ["LOG2_LATENCY", "log2_datapath", "Log2Unit"]


def log2_datapath(cfg, stage, x, *, name="log2", over=None, under=None):
    """log2 of ``x``, :data:`LOG2_LATENCY` steps later: ``(value, zero)``.

    ``over`` and ``under`` (one bit each, beside ``x``; both or neither)
    make ``x`` a clamped input: above the range, the largest input
    ``2**width - 1``; below it (``under`` first), 0. The leading one and
    the shift see ``x``'s bits and the clamp is applied after them (the
    table read, the remainder, the exponent and the zero flag), so that a
    caller can register a sum's bits and its two limit flags with no
    multiplexer in front of the register.

    1. ``lead``: leading-one detection e;
    2. ``normalize``: the mantissa below the leading one, and the table
       read at the mantissa's top bits;
    3. ``interpolate``: slope times the remaining mantissa bits;
    4. ``sum``: base plus the rounded product;
    5. ``value``: that rounded off the guard bits, plus ``e - frac_bits``
       as the integer part. log2(0) gives ``zero`` and the value
       ``cfg.log_zero``.

    Steps 4 and 5 are apart so that no two carry chains are in series;
    the shift is in step 2, not after the detector in step 1, where the
    two in series were the normalized light unit's critical path
    (docs/arithmetic.md).
    """
    table = cfg.table
    clamped = over is not None
    x, = stage.placed(x, name=f"{name}_in")
    with stage.scope(name, start=x):
        with stage.step("lead"):
            e = stage.reg(leading_one(x), name="exp", shape=range(cfg.width))
            zero = stage.reg((x == 0) if not clamped else under | (~over & (x == 0)),
                             name="zero")
            if clamped:
                over = stage.reg(over, name="over")
        with stage.step("normalize"):
            shift = (cfg.width - 1 - e)[:max(1, (cfg.width - 1).bit_length())]
            mant = (stage.at(x, name="x") << shift)[:cfg.mant_bits]
            index, rem = mant[cfg.rem_bits:], mant[:cfg.rem_bits]
            if clamped:       # the largest input: the leading one on top, the mantissa all ones
                ones = (1 << cfg.mant_bits) - 1
                index = Mux(over, ones >> cfg.rem_bits, index)
                rem = Mux(over, ones & ((1 << cfg.rem_bits) - 1), rem)
                e = Mux(over, cfg.width - 1, e)
            word = stage.lookup(table.words(), table.word_width, index, name="table")
            rem = stage.reg(rem if cfg.rem_bits else Const(0, 1), name="rem",
                            shape=unsigned(max(1, cfg.rem_bits)))
            e = stage.reg(e, name="exp", shape=range(cfg.width))
        base, slope = word[:table.base_width], word[table.base_width:]
        with stage.step("interpolate"):
            prod = product_parts(stage, slope, rem, name="prod")
        with stage.step("sum"):
            # base + round(prod >> rem_bits), as one sum (base is a multiple
            # of 2^rem_bits there, so the rounding is the same)
            total = sum_parts(prod, stage.at(base, name="base") << cfg.rem_bits)
            frac = stage.reg(round_shift_right(total, cfg.rem_bits), name="frac")
        with stage.step("value"):
            zero = stage[zero]
            value = ((stage[e] - cfg.frac_bits) << cfg.log_frac) \
                + round_shift_right(frac, cfg.guard_bits)
            value = stage.reg(Mux(zero, cfg.log_zero, value), name="value",
                              shape=signed(cfg.log_width))
            zero = stage.reg(zero, name="zero")
    return value, zero


@lru_cache(maxsize=None)
def _latency(cfg):
    return latency_of(partial(log2_datapath, cfg), unsigned(cfg.width))


def __getattr__(name):
    # the module's latency constant, built on first use (hdl.pipeline.measure)
    if name == "LOG2_LATENCY":
        return _latency(Log2Config())
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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

    def datapath(self, stage, x):
        value, zero = log2_datapath(self.cfg, stage, x)
        return {"value": value, "zero": zero}
