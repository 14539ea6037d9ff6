"""Log-space power: x^n = 2^(n * log2 x), for the specular term."""

from functools import lru_cache, partial

from amaranth.hdl import Mux, Value, signed, unsigned
from amaranth.lib.data import StructLayout

from ..formats import PowerConfig, DOT
from .arith import floor_at_min, product_parts, sum_parts
from .exp2 import exp2_datapath
from .log2 import log2_datapath
from .pipeline import StreamPipeline, latency_of


__all__ = ["POWER_LATENCY", "SCALE_LOG_LATENCY", "power_datapath", "scale_log", "PowerUnit"]

#: The low part of log2 x that meets n in one 18 x 18 DSP block.
_LOW_BITS = 17


def scale_log(cfg, stage, log_x, n, *, name):
    """``max(n * min(log_x, 0), -exp_clamp)``, :data:`SCALE_LOG_LATENCY`
    steps later (n is read at ``log_x``'s step, or is held).

    The product n * log2 x is this unit's own small multiplier, split as
    n * low + (n * high) << 17 (low: the 17 low bits of log2 x, unsigned;
    high: the rest, signed) so that the wide part fits one DSP block and
    nothing sits between the log2 register and the multiplier.
    """
    log_x = Value.cast(log_x)
    # -exp_clamp is the least value of exp2's input: the clamp is a test of
    # the sum's top bits, in the step of the sum
    width = cfg.exp2.in_width
    assert -cfg.exp_clamp << cfg.log_frac == -(1 << (width - 1))
    with stage.scope(name, start=log_x):
        with stage.step("product"):
            n = stage.at(n, name="n")
            positive = stage.reg(~log_x[-1] & (log_x != 0), name="gt1")   # x > 1 is taken as 1
            if len(log_x) <= _LOW_BITS:          # narrow enough for one DSP block as it is
                scaled = sum_parts(product_parts(stage, n, log_x, name="scaled"))
            else:
                low = product_parts(stage, n, log_x[:_LOW_BITS], name="scaled_low")
                high = stage.reg(n * log_x[_LOW_BITS:].as_signed(), name="scaled_high")
                scaled = sum_parts(low, high << _LOW_BITS)
        with stage.step("clamp"):
            return stage.reg(Mux(positive, 0, floor_at_min(scaled, width)), name="clamped",
                             shape=signed(width))


def power_datapath(cfg, stage, x, n, *, name="pow", n_held=False, over=None, under=None):
    """x^n in the :data:`DOT` format, :data:`POWER_LATENCY` steps later:
    log2 x, n times it and the clamp (:func:`scale_log`), exp2.

    ``over`` and ``under`` make ``x`` a clamped input, applied inside the
    log2 (see :func:`~hshade.hdl.log2.log2_datapath`).

    ``n_held``: n is held stable while its items are in flight (the light
    unit's configured exponent), so one register takes it, not a delay line
    beside log2 x: that register can sit by the multiplier it feeds, where
    the end of a delay line sat by the line (the whole module's critical
    path once ran from it)."""
    x, = stage.placed(x, name=f"{name}_in")      # (n may be held)
    with stage.scope(name, start=x):
        log_x, zero = log2_datapath(cfg.log2, stage, x, name="log2", over=over, under=under)
        if n_held:
            n = stage.reg(n, name="n_held")
        y = scale_log(cfg, stage, log_x, n, name="scale")
        value, _ = exp2_datapath(cfg.exp2, stage, y, name="exp2")
        return Mux(stage[zero], 0, value)


@lru_cache(maxsize=None)
def _latencies(cfg):
    """(scale_log, the whole datapath) latencies."""
    def scale(stage, log_x, n):
        return scale_log(cfg, stage, log_x, n, name="scale")
    log_shape = signed(cfg.log2.log_width)
    return (latency_of(scale, log_shape, unsigned(cfg.n_width)),
            latency_of(partial(power_datapath, cfg), DOT.shape, unsigned(cfg.n_width)))


def __getattr__(name):
    # the module's latency constants, built on first use (hdl.pipeline.measure)
    if name == "SCALE_LOG_LATENCY":
        return _latencies(PowerConfig())[0]
    if name == "POWER_LATENCY":
        return _latencies(PowerConfig())[1]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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

    def datapath(self, stage, payload):
        # the output Mux is not registered: it selects between a register and 0
        return power_datapath(self.cfg, stage, payload.x, payload.n)
