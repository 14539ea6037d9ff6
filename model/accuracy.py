"""Accuracy of the log-space units against float64, measured in NumPy.

Every figure is measured here, at run time: exhaustively where the domain is
small (log2, exp2, power for each n), on a fixed-seed random sample of 10^6
operand pairs for the divider.
"""

import numpy as np

from ..formats import Log2Config, Exp2Config, DividerConfig, PowerConfig
from .divider import divide, divide_ideal
from .exp2 import exp2, exp2_ideal
from .light import light_accuracy, light_float_accuracy
from .log2 import log2, log2_ideal
from .power import power, power_ideal


__all__ = ["DIVIDER_SAMPLES", "log2_accuracy", "exp2_accuracy", "divider_accuracy",
           "power_accuracy", "light_float_figures", "arithmetic_accuracy"]

DIVIDER_SAMPLES = 1_000_000
#: Relative errors of exp2 and power are taken where the result is at least
#: this many output LSBs, so that they measure the arithmetic, not the
#: output's last-bit rounding of tiny results (which the absolute error covers).
REL_FLOOR_LSB = 4096


def _figures(got, ideal, rel_mask):
    err = np.abs(got - ideal)
    rel = err[rel_mask] / np.abs(ideal[rel_mask])
    return {"max_abs_err": float(err.max()), "max_rel_err": float(rel.max()),
            "samples": int(err.size)}


def log2_accuracy(cfg=Log2Config()):
    """Every non-zero input; relative error where log2 x is not 0."""
    x = np.arange(1, 1 << cfg.width)
    value, _ = log2(x, cfg)
    ideal = log2_ideal(x, cfg)
    return _figures(value / (1 << cfg.log_frac), ideal, ideal != 0)


def exp2_accuracy(cfg=Exp2Config()):
    """Every input whose result is in range (not saturated)."""
    y = np.arange(-(1 << (cfg.in_width - 1)), 1 << (cfg.in_width - 1))
    value, overflow = exp2(y, cfg)
    ideal = exp2_ideal(y, cfg)
    keep = ~overflow & (ideal * (1 << cfg.out_frac) < cfg.out_max)
    got = value[keep] / (1 << cfg.out_frac)
    ideal = ideal[keep]
    return _figures(got, ideal, ideal >= REL_FLOOR_LSB / (1 << cfg.out_frac))


def divider_accuracy(cfg=DividerConfig(), samples=DIVIDER_SAMPLES, seed=0):
    """Random A over its whole range and B from 1 to its maximum; relative
    error where A is not 0."""
    rng = np.random.default_rng(seed)
    lo = -(1 << (cfg.a_width - 1)) if cfg.a_signed else 0
    hi = 1 << (cfg.a_width - cfg.a_signed)
    a = rng.integers(lo, hi, samples)
    b = rng.integers(1, 1 << cfg.b_width, samples)
    quot, _ = divide(a, b, cfg)
    return _figures(quot / (1 << cfg.quot_frac), divide_ideal(a, b), a != 0)


def power_accuracy(cfg=PowerConfig(), exponents=None):
    """Every x in [0, 1] for every n from 1 to ``max_exponent``, against the
    exact power of the same quantized x; errors in units of full scale."""
    exponents = range(1, cfg.max_exponent + 1) if exponents is None else exponents
    x = np.arange(0, cfg.fmt.one + 1)
    worst = {"max_abs_err": 0.0, "max_rel_err": 0.0, "samples": 0, "worst_n": None}
    for n in exponents:
        got = power(x, n, cfg) / cfg.fmt.one
        ideal = power_ideal(x, n, cfg)
        fig = _figures(got, ideal, ideal >= REL_FLOOR_LSB / cfg.fmt.one)
        if fig["max_abs_err"] > worst["max_abs_err"]:
            worst["worst_n"] = n
        worst["max_abs_err"] = max(worst["max_abs_err"], fig["max_abs_err"])
        worst["max_rel_err"] = max(worst["max_rel_err"], fig["max_rel_err"])
        worst["samples"] += fig["samples"]
    return worst


def light_float_figures():
    """``light_float`` of ``hshade accuracy --json``: the light unit end to
    end from the float lighting, for every n in 1..255, normalized and
    plain (:func:`hshade.model.light.light_float_accuracy`)."""
    figures = {}
    for name, normalize in (("normalize", True), ("plain", False)):
        fig = light_float_accuracy(normalize)
        fig.pop("normalize")
        figures[name] = fig | {"unit": "8-bit LSB"}
    return figures


def arithmetic_accuracy():
    """The figures of ``hshade accuracy --json``."""
    light = light_accuracy(normalize=True)
    return {
        "light": {k: light[k] for k in ("max_abs_err", "max_rel_err", "samples")}
                 | {"unit": "8-bit LSB", "normalize": True},
        "light_float": light_float_figures(),
        "log2": log2_accuracy(),
        "exp2": exp2_accuracy(),
        "divider": divider_accuracy(),
        "power": power_accuracy(),
        "mitchell": {
            "divider": divider_accuracy(DividerConfig(table_kind="mitchell")),
            "power": power_accuracy(PowerConfig(table_kind="mitchell")),
        },
    }
