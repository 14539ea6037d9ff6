"""Log-space divider: A / B = A * 2^(-log2 B), the paper's Eq. 3."""

from functools import lru_cache, partial

from amaranth.hdl import Const, Mux, signed, unsigned
from amaranth.lib.data import StructLayout

from ..formats import DividerConfig
from .arith import shift_round, sum_parts
from .dsp import DSP_WIDTH
from .exp2 import exp2_mantissa_datapath, output_shift
from .log2 import log2_datapath
from .pipeline import StreamPipeline, latency_of


__all__ = ["DIVIDER_LATENCY", "divider_datapath", "DividerUnit"]


def divider_datapath(cfg, stage, a, b, *, name="div"):
    """A / B, :data:`DIVIDER_LATENCY` steps later: ``(quotient, div_zero)``.

    The reciprocal 2^(-log2 B) comes out of the antilog as a mantissa in [1, 2)
    and an exponent, so one multiplier |A| * mantissa and one shift give the
    quotient with no precision lost to a fixed-point reciprocal. |A| (step
    ``abs``) waits beside log2 B, the negation and the antilog's mantissa;
    then |A| times the mantissa (:func:`_scaled`), the shift amounts beside
    its last step, the shift, the saturation for B = 0, the sign of A.
    """
    a, b = stage.placed(a, b, name=f"{name}_in")
    with stage.scope(name, start=a):
        with stage.step("abs"):
            a_neg = (a < 0) if cfg.a_signed else 0
            a_mag = stage.reg(Mux(a_neg, -a, a), name="amag", shape=unsigned(cfg.a_mag_width))
            a_neg = stage.reg(a_neg, name="aneg", shape=1) if cfg.a_signed else Const(0, 1)
        log_b, b_zero = log2_datapath(cfg.log2, stage, b, name="log2")
        # 2^(-log2 B): the reciprocal
        with stage.step("negate"):
            neg_log = stage.reg(-log_b, name="neglog", shape=signed(cfg.exp2.in_width))
        mant, exp = exp2_mantissa_datapath(cfg.exp2, stage, neg_log, name="exp2")
        prod, a_zero = _scaled(cfg, stage, a_mag, mant)
        # the shift that puts the product at the quotient's scale
        with stage.step("amounts", at=stage.step_of(prod)):
            right, left = output_shift(cfg.exp2, stage, exp, bias=cfg.quot_frac - cfg.mant_frac,
                                       shift_min=cfg.product_shift_min,
                                       shift_max=cfg.product_shift_max)
        with stage.step("shift"):
            mag, _ = shift_round(stage, prod, right, left, out_width=cfg.quot_mag_width,
                                 name="prod")
        # B = 0 saturates to the largest magnitude, with the sign of A
        with stage.step("saturate"):
            b_zero_now = stage[b_zero]
            mag = Mux(b_zero_now, Mux(stage.at(a_zero, name="azero"), 0, cfg.quot_max), mag)
            mag = stage.reg(mag, name="qmag")
        with stage.step("sign"):
            quot_shape = signed(cfg.quot_width) if cfg.a_signed else unsigned(cfg.quot_width)
            quot = stage.reg(Mux(stage[a_neg], -mag, mag), name="quot", shape=quot_shape)
            div_zero = stage.reg(stage[b_zero], name="divzero")
    return quot, div_zero


def _scaled(cfg, stage, a_mag, mant):
    """|A| times the reciprocal's mantissa, as |A| * 2^mant_frac + |A| *
    (mantissa - 1), in three steps: the products (the low part one DSP
    block); the low part's sum and the high product's rows summed; the
    whole. Returns ``(product, a_zero)``, the flag |A| = 0 made in the
    first step."""
    frac = mant[:cfg.mant_frac]
    with stage.step("products"):
        a_now = stage[a_mag]
        cut = min(len(a_mag), DSP_WIDTH)
        low = stage.product(a_now[:cut], frac, name="prodlow")
        high = (_high_product(stage, a_now[cut:], frac, name="prodhigh")
                if len(a_mag) > cut else None)
        a_zero = a_now == 0
    with stage.step("sums"):
        low = stage.reg(low + (stage[a_mag] << cfg.mant_frac), name="prodlow_sum")
        if high is not None:
            low = low + (stage.reg(high, name="prodhigh") << cut)
    with stage.step("product"):
        return stage.reg(low, name="prod"), a_zero


def _high_product(stage, a_high, frac, *, name):
    """``a_high * frac`` for the few bits of |A| above a DSP block's operand,
    in logic over two steps: the rows in pairs, ``frac`` gated by two bits
    of ``a_high`` (one carry chain each), registered in this step; their
    sum returned, for the caller to register in the next. Yosys's Booth
    tree of the whole product in one step, seven logic levels and a carry
    chain, was the whole module's critical path (docs/arithmetic.md). The
    rows are written out because Yosys's Booth pass leaves a 3-bit operand
    alone, and synthesis then puts the product in a DSP block."""
    pairs = []
    for k in range(0, len(a_high), 2):
        rows = [Mux(a_high[i], frac << (i - k), 0) for i in range(k, min(k + 2, len(a_high)))]
        pairs.append((stage.reg(sum(rows[1:], rows[0]), name=f"{name}{k}"), k))
    return sum_parts(pairs)


@lru_cache(maxsize=None)
def _latency(cfg):
    a_shape = (signed if cfg.a_signed else unsigned)(cfg.a_width)
    return latency_of(partial(divider_datapath, cfg), a_shape, unsigned(cfg.b_width))


def __getattr__(name):
    # the module's latency constant, built on first use (hdl.pipeline.measure);
    # every parameter set has the same (tests/test_schedule.py)
    if name == "DIVIDER_LATENCY":
        return _latency(DividerConfig())
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class DividerUnit(StreamPipeline):
    """A / B in log space, one result per cycle.

    Parameters (keyword-only; see :class:`hshade.formats.DividerConfig`)
    ----------
    a_width, a_signed : dividend, an integer
    b_width : divisor, an unsigned integer
    quot_frac : fractional bits of the quotient
    log_frac, table_size, mant_frac : the log2 and exp2 precision

    Members
    -------
    i : In(stream.Signature(StructLayout({"a": a_shape, "b": unsigned(b_width)})))
    o : Out(stream.Signature(StructLayout({"quotient": quot_shape, "div_zero": 1})))
    """
    def __init__(self, **params):
        self.cfg = cfg = DividerConfig(**params)
        a_shape = (signed if cfg.a_signed else unsigned)(cfg.a_width)
        q_shape = (signed if cfg.a_signed else unsigned)(cfg.quot_width)
        super().__init__(StructLayout({"a": a_shape, "b": unsigned(cfg.b_width)}),
                         StructLayout({"quotient": q_shape, "div_zero": 1}))

    def datapath(self, stage, payload):
        quot, div_zero = divider_datapath(self.cfg, stage, payload.a, payload.b)
        return {"quotient": quot, "div_zero": div_zero}
