"""Log-space divider: A / B = A * 2^(-log2 B), the paper's Eq. 3."""

from amaranth.hdl import Mux, signed, unsigned
from amaranth.lib.data import StructLayout

from ..formats import DividerConfig
from .arith import shift_round, sum_parts
from .dsp import DSP_WIDTH
from .exp2 import EXP2_MANTISSA_LATENCY, exp2_mantissa_datapath, output_shift
from .log2 import LOG2_LATENCY, log2_datapath
from .pipeline import StreamPipeline


__all__ = ["DIVIDER_LATENCY", "divider_datapath", "DividerUnit"]

#: log2 B, negate, 2^(-log2 B), |A| times the mantissa (3), shift (2), sign.
DIVIDER_LATENCY = LOG2_LATENCY + 1 + EXP2_MANTISSA_LATENCY + 3 + 2 + 1


def divider_datapath(cfg, stage, a, b, *, name="div"):
    """A / B, ``DIVIDER_LATENCY`` steps later: ``(quotient, div_zero)``.

    The reciprocal 2^(-log2 B) comes out of the antilog as a mantissa in [1, 2)
    and an exponent, so one multiplier |A| * mantissa and one shift give the
    quotient with no precision lost to a fixed-point reciprocal.
    """
    a_neg = (a < 0) if cfg.a_signed else 0
    a_mag = stage.reg(Mux(a_neg, -a, a), name=f"{name}_amag1", shape=unsigned(cfg.a_mag_width))
    a_neg = stage.reg(a_neg, name=f"{name}_aneg1", shape=1)
    log_b, b_zero = log2_datapath(cfg.log2, stage, b, name=f"{name}_log2")
    a_mag = stage.delay(a_mag, LOG2_LATENCY - 1, name=f"{name}_amag")
    a_neg = stage.delay(a_neg, LOG2_LATENCY - 1, name=f"{name}_aneg")
    # 2^(-log2 B): the reciprocal
    neg_log = stage.reg(-log_b, name=f"{name}_neglog", shape=signed(cfg.exp2.in_width))
    steps = 1 + EXP2_MANTISSA_LATENCY
    a_mag, a_neg = (stage.delay(a_mag, steps, name=f"{name}_amag_r"),
                    stage.delay(a_neg, steps, name=f"{name}_aneg_r"))
    b_zero = stage.delay(b_zero, steps, name=f"{name}_bzero")
    mant, exp, _ = exp2_mantissa_datapath(cfg.exp2, stage, neg_log, name=f"{name}_exp2")
    # |A| * reciprocal as |A| * 2^mant_frac + |A| * (mantissa - 1), in
    # three steps: the products; the low part's sum and the high product's
    # rows summed; the whole
    frac = mant[:cfg.mant_frac]
    cut = min(len(a_mag), DSP_WIDTH)
    low = stage.product(a_mag[:cut], frac, name=f"{name}_prodlow")
    a_mag_p = stage.reg(a_mag, name=f"{name}_amag_p")
    low = stage.reg(low + (a_mag_p << cfg.mant_frac), name=f"{name}_prodlow_sum")
    if len(a_mag) > cut:
        high = stage.reg(_high_product(stage, a_mag[cut:], frac, name=name),
                         name=f"{name}_prodhigh")
        low = low + (high << cut)
    prod = stage.reg(low, name=f"{name}_prod")
    exp = stage.delay(exp, 2, name=f"{name}_exp_p")
    # the shift that puts the product at the quotient's scale
    right, left = output_shift(cfg.exp2, stage, exp, bias=cfg.quot_frac - cfg.mant_frac,
                               shift_min=cfg.product_shift_min,
                               shift_max=cfg.product_shift_max, name=name)
    a_neg, b_zero = stage.delay(a_neg, 4, name=f"{name}_aneg_p"), stage.delay(b_zero, 4, name=f"{name}_bzero_p")
    a_zero = stage.delay(a_mag == 0, 4, name=f"{name}_azero_p")
    mag, _ = shift_round(stage, prod, right, left, out_width=cfg.quot_mag_width, name=name)
    # B = 0 saturates to the largest magnitude, with the sign of A
    mag = Mux(b_zero, Mux(a_zero, 0, cfg.quot_max), mag)
    mag = stage.reg(mag, name=f"{name}_qmag")
    a_neg, b_zero = stage.delay(a_neg, 1, name=f"{name}_aneg_q"), stage.delay(b_zero, 1, name=f"{name}_bzero_q")
    quot_shape = signed(cfg.quot_width) if cfg.a_signed else unsigned(cfg.quot_width)
    quot = stage.reg(Mux(a_neg, -mag, mag), name=f"{name}_quot", shape=quot_shape)
    return quot, stage.reg(b_zero, name=f"{name}_divzero")


def _high_product(stage, a_high, frac, *, name):
    """``a_high * frac`` for the few bits of |A| above a DSP block's operand,
    in logic over two steps: the rows in pairs, ``frac`` gated by two bits
    of ``a_high`` (one carry chain each), registered; their sum returned
    (the caller registers it). Yosys's Booth tree of the whole product was
    seven logic levels and a carry chain in one step, the whole module's
    critical path on an ECP5 (10.2 ns). The rows are written out because
    Yosys's Booth pass leaves a 3-bit operand alone, and synthesis then
    puts the product in a DSP block."""
    pairs = []
    for k in range(0, len(a_high), 2):
        rows = [Mux(a_high[i], frac << (i - k), 0) for i in range(k, min(k + 2, len(a_high)))]
        pairs.append((stage.reg(sum(rows[1:], rows[0]), name=f"{name}_prodhigh{k}"), k))
    return sum_parts(pairs)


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

    @property
    def latency(self):
        return DIVIDER_LATENCY

    def datapath(self, stage, payload):
        quot, div_zero = divider_datapath(self.cfg, stage, payload.a, payload.b)
        return {"quotient": quot, "div_zero": div_zero}
