"""Antilog (exp2) converter: fixed-point log value in, linear value out."""

from functools import lru_cache, partial

from amaranth.hdl import signed, unsigned
from amaranth.lib.data import StructLayout

from ..formats import Exp2Config
from .arith import product_parts, round_shift_right, shift_amounts, shift_round, sum_parts
from .pipeline import StreamPipeline, latency_of


__all__ = ["EXP2_MANTISSA_LATENCY", "EXP2_LATENCY", "exp2_mantissa_datapath",
           "output_shift", "exp2_datapath", "Exp2Unit"]


def exp2_mantissa_datapath(cfg, stage, y, *, name="exp2"):
    """2^y as a mantissa and an exponent: ``(mant, exp)`` with 2^y ~ mant *
    2^(exp - mant_frac), mant in [1, 2) (``mant_width`` bits), made
    :data:`EXP2_MANTISSA_LATENCY` steps after ``y``, and exp = floor(y)
    (signed), made in step 1, for the caller to read where it needs it.

    1. ``lookup``: the table read at the top bits of frac(y);
    2. ``interpolate``: slope times the remaining fraction bits;
    3. ``mantissa``: 1 + base + the rounded product.
    """
    table = cfg.table
    y, = stage.placed(y, name=f"{name}_in")
    with stage.scope(name, start=y):
        with stage.step("lookup"):
            word = stage.lookup(table.words(), table.word_width, y[cfg.rem_bits:cfg.in_frac],
                                name="table")
            rem = stage.reg(y[:cfg.rem_bits] if cfg.rem_bits else 0, name="rem",
                            shape=unsigned(max(1, cfg.rem_bits)))
            exp = stage.reg(y >> cfg.in_frac, name="exp", shape=signed(cfg.exp_width))
        base, slope = word[:table.base_width], word[table.base_width:]
        with stage.step("interpolate"):
            prod = product_parts(stage, slope, rem, name="prod")
        with stage.step("mantissa"):
            # 1 + base + round(prod >> rem_bits), as one sum (see log2)
            one_base = ((1 << cfg.mant_frac) + stage.at(base, name="base")) << cfg.rem_bits
            mant = stage.reg(round_shift_right(sum_parts(prod, one_base), cfg.rem_bits),
                             name="mant", shape=unsigned(cfg.mant_width))
    return mant, exp


def output_shift(cfg, stage, exp, *, bias, shift_min, shift_max, name="shift"):
    """The right and left shift amounts for ``exp + bias``, registered: in
    the step before the shift, so that the negation does not sit in front
    of the barrel shifter."""
    right, left = shift_amounts(stage[exp] + bias, shift_min=shift_min, shift_max=shift_max)
    return stage.reg(right, name=f"{name}_right"), stage.reg(left, name=f"{name}_left")


def exp2_datapath(cfg, stage, y, *, name="exp2"):
    """2^y in the output format, :data:`EXP2_LATENCY` steps later:
    ``(value, overflow)``. After the mantissa datapath:

    3. ``amounts`` (beside the mantissa): the shift amounts;
    4. ``shift``: the mantissa shifted to the output scale;
    5. ``round``: rounded and saturated.
    """
    mant, exp = exp2_mantissa_datapath(cfg, stage, y, name=name)
    with stage.scope(name, start=mant):
        with stage.step("amounts", at=stage.step_of(mant)):
            right, left = output_shift(cfg, stage, exp, bias=cfg.out_frac - cfg.mant_frac,
                                       shift_min=cfg.shift_min, shift_max=cfg.shift_max)
        with stage.step("shift"):
            value, overflow = shift_round(stage, mant, right, left, out_width=cfg.out_width,
                                          name="mant")
        with stage.step("round"):
            return stage.reg(value, name="value"), stage.reg(overflow, name="overflow")


@lru_cache(maxsize=None)
def _latencies(cfg):
    """(mantissa datapath, whole datapath) latencies."""
    return (latency_of(lambda stage, y: exp2_mantissa_datapath(cfg, stage, y)[0],
                       signed(cfg.in_width)),
            latency_of(partial(exp2_datapath, cfg), signed(cfg.in_width)))


def __getattr__(name):
    # the module's latency constants, built on first use (hdl.pipeline.measure)
    if name == "EXP2_MANTISSA_LATENCY":
        return _latencies(Exp2Config())[0]
    if name == "EXP2_LATENCY":
        return _latencies(Exp2Config())[1]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class Exp2Unit(StreamPipeline):
    """Fixed-point 2^y, one result per cycle.

    Parameters (keyword-only; see :class:`hshade.formats.Exp2Config`)
    ----------
    in_width, in_frac : input format, signed
    out_width, out_frac : output format, unsigned
    table_size : intervals of the fraction table (a power of two)
    mant_frac : fractional bits of the table and the mantissa

    Members
    -------
    i : In(stream.Signature(signed(in_width)))
    o : Out(stream.Signature(StructLayout({"value": unsigned(out_width), "overflow": 1})))
    """
    def __init__(self, **params):
        self.cfg = Exp2Config(**params)
        super().__init__(signed(self.cfg.in_width),
                         StructLayout({"value": unsigned(self.cfg.out_width), "overflow": 1}))

    def datapath(self, stage, y):
        value, overflow = exp2_datapath(self.cfg, stage, y)
        return {"value": value, "overflow": overflow}
