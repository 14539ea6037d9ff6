"""Log-space power: x^n = 2^(n * log2 x), for the specular term."""

from amaranth.hdl import Mux, Value, signed, unsigned
from amaranth.lib.data import StructLayout

from ..formats import PowerConfig, DOT
from .arith import floor_at_min, product_parts, sum_parts
from .exp2 import EXP2_LATENCY, exp2_datapath
from .log2 import LOG2_LATENCY, log2_datapath
from .pipeline import StreamPipeline


__all__ = ["POWER_LATENCY", "SCALE_LOG_LATENCY", "power_datapath", "scale_log", "PowerUnit"]



#: Pipeline steps of :func:`scale_log`.
SCALE_LOG_LATENCY = 2
#: The low part of log2 x that meets n in one 18 x 18 DSP block.
_LOW_BITS = 17
#: log2 x, times n and clamp, exp2.
POWER_LATENCY = LOG2_LATENCY + SCALE_LOG_LATENCY + EXP2_LATENCY


def scale_log(cfg, stage, log_x, n, *, name):
    """``max(n * min(log_x, 0), -exp_clamp)``, ``SCALE_LOG_LATENCY`` steps later.

    The product n * log2 x is this unit's own small multiplier, split as
    n * low + (n * high) << 17 (low: the 17 low bits of log2 x, unsigned;
    high: the rest, signed) so that the wide part fits one DSP block and
    nothing sits between the log2 register and the multiplier.
    """
    log_x = Value.cast(log_x)
    positive = stage.reg(~log_x[-1] & (log_x != 0), name=f"{name}_gt1")   # x > 1 is taken as 1
    if len(log_x) <= _LOW_BITS:          # narrow enough for one DSP block as it is
        scaled = sum_parts(product_parts(stage, n, log_x, name=f"{name}_scaled"))
    else:
        low = product_parts(stage, n, log_x[:_LOW_BITS], name=f"{name}_scaled_low")
        high = stage.reg(n * log_x[_LOW_BITS:].as_signed(), name=f"{name}_scaled_high")
        scaled = sum_parts(low, high << _LOW_BITS)
    # -exp_clamp is the least value of exp2's input: the clamp is a test of
    # the sum's top bits, in the step of the sum
    width = cfg.exp2.in_width
    assert -cfg.exp_clamp << cfg.log_frac == -(1 << (width - 1))
    clamped = Mux(positive, 0, floor_at_min(scaled, width))
    return stage.reg(clamped, name=f"{name}_clamped", shape=signed(width))


def power_datapath(cfg, stage, x, n, *, name="pow", n_held=False, over=None, under=None):
    """x^n in the :data:`DOT` format, ``POWER_LATENCY`` steps later.

    ``over`` and ``under`` make ``x`` a clamped input, applied inside the
    log2 (see :func:`~hshade.hdl.log2.log2_datapath`).

    ``n_held``: n is held stable while its items are in flight (the light
    unit's configured exponent), so one register takes it, not a delay line
    beside log2 x: that register can sit by the multiplier it feeds, where
    the end of a delay line sat by the line (on an ECP5 the whole module's
    critical path ran from it)."""
    log_x, zero = log2_datapath(cfg.log2, stage, x, name=f"{name}_log2", over=over, under=under)
    n = (stage.reg(n, name=f"{name}_n_held") if n_held
         else stage.delay(n, LOG2_LATENCY, name=f"{name}_n"))
    y = scale_log(cfg, stage, log_x, n, name=name)
    zero = stage.delay(zero, SCALE_LOG_LATENCY + EXP2_LATENCY, name=f"{name}_zero")
    value, _ = exp2_datapath(cfg.exp2, stage, y, name=f"{name}_exp2")
    return Mux(zero, 0, value)


class PowerUnit(StreamPipeline):
    """x^n in log space, one result per cycle.

    Parameters (keyword-only; see :class:`hshade.formats.PowerConfig`)
    ----------
    max_exponent : largest n (sets the width of the n field)
    log_frac, table_size, mant_frac : the log2 and exp2 precision

    Members
    -------
    i : In(stream.Signature(StructLayout({"x": DOT.shape, "n": unsigned(n_width)})))
    o : Out(stream.Signature(DOT.shape))
    """
    def __init__(self, **params):
        self.cfg = cfg = PowerConfig(**params)
        super().__init__(StructLayout({"x": DOT.shape, "n": unsigned(cfg.n_width)}), DOT.shape)

    @property
    def latency(self):
        return POWER_LATENCY

    def datapath(self, stage, payload):
        # the output Mux is not registered: it selects between a register and 0
        return power_datapath(self.cfg, stage, payload.x, payload.n)
