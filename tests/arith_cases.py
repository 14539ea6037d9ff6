"""Stimulus and model expectations for the log-space units, shared by the
Amaranth-simulator tests and the Verilator tests."""

import numpy as np

from hshade.formats import DOT, DividerConfig
from hshade.hdl.divider import DividerUnit
from hshade.hdl.exp2 import Exp2Unit
from hshade.hdl.log2 import Log2Unit
from hshade.hdl.power import PowerUnit
from hshade.model.divider import divide
from hshade.model.exp2 import exp2
from hshade.model.log2 import log2
from hshade.model.power import power
from hshade.sim.engines.harness import records


RANDOM_PAIRS = 20_000


def log2_case(xs):
    value, zero = log2(xs)
    return Log2Unit(), [int(x) for x in xs], records(value=value, zero=zero)


def exp2_case(ys):
    value, overflow = exp2(ys)
    return Exp2Unit(), [int(y) for y in ys], records(value=value, overflow=overflow)


def divider_case(a, b, **params):
    quot, div_zero = divide(a, b, DividerConfig(**params))
    return DividerUnit(**params), records(a=a, b=b), records(quotient=quot, div_zero=div_zero)


def power_case(x, n):
    return PowerUnit(), records(x=x, n=n), [int(p) for p in power(x, n)]


def divider_operands(seed=1):
    cfg = DividerConfig()
    a_max, b_max = (1 << (cfg.a_width - 1)) - 1, (1 << cfg.b_width) - 1
    edges_a = [0, 1, -1, a_max, -a_max - 1, 2, -2, 1 << 10, -(1 << 10), 12345, -12345]
    edges_b = [0, 1, 2, 3, b_max, b_max - 1, 1 << 5, 1 << 11, 100]
    ea, eb = np.meshgrid(edges_a, edges_b)
    rng = np.random.default_rng(seed)
    a = np.concatenate([ea.ravel(), rng.integers(-a_max - 1, a_max + 1, RANDOM_PAIRS)])
    b = np.concatenate([eb.ravel(), rng.integers(0, b_max + 1, RANDOM_PAIRS)])
    return a, b


def power_operands(seed=2):
    one = DOT.one
    edges_x = [0, 1, 2, one // 2, one - 1, one, one + 1, DOT.raw_max, 1 << 10, 31000]
    edges_n = [0, 1, 2, 3, 64, 127, 128, 255]
    ex, en = np.meshgrid(edges_x, edges_n)
    rng = np.random.default_rng(seed)
    x = np.concatenate([ex.ravel(), rng.integers(0, one + 1, RANDOM_PAIRS)])
    n = np.concatenate([en.ravel(), rng.integers(1, 129, RANDOM_PAIRS)])
    return x, n
