"""The model's arithmetic: the named edge cases and the accuracy targets."""

import numpy as np

from hshade.formats import DOT, Log2Config, Exp2Config, DividerConfig, PowerConfig
from hshade.model.accuracy import divider_accuracy, power_accuracy, log2_accuracy
from hshade.model.divider import divide
from hshade.model.exp2 import exp2
from hshade.model.log2 import log2
from hshade.model.power import power


def test_log2_zero_is_flagged():
    value, zero = log2([0, 1])
    assert zero.tolist() == [True, False]
    assert value[0] == Log2Config().log_zero
    assert value[1] == Log2Config().log_min


def test_log2_exact_at_powers_of_two():
    cfg = Log2Config()
    x = 1 << np.arange(16)
    value, _ = log2(x)
    assert value.tolist() == [(k - cfg.frac_bits) << cfg.log_frac for k in range(16)]


def test_exp2_saturates_and_underflows():
    cfg = Exp2Config()
    value, overflow = exp2([cfg.exp_max << cfg.in_frac, 0, -(1 << 15)])
    assert overflow.tolist() == [True, False, False]
    assert value.tolist() == [cfg.out_max, 1 << cfg.out_frac, 0]


def test_divider_by_zero_saturates_with_the_sign_of_a():
    cfg = DividerConfig()
    quot, div_zero = divide([5, -5, 0, 7], [0, 0, 0, 1])
    assert div_zero.tolist() == [True, True, True, False]
    assert quot.tolist() == [cfg.quot_max, -cfg.quot_max, 0, 7 << cfg.quot_frac]


def test_divider_exact_for_powers_of_two():
    cfg = DividerConfig()
    b = 1 << np.arange(cfg.b_width)
    quot, _ = divide(np.full_like(b, 1000), b)
    assert quot.tolist() == [(1000 << cfg.quot_frac) >> k for k in range(cfg.b_width)]


def test_power_edges():
    one = DOT.one
    assert power([0, 0, 0], [1, 64, 128]).tolist() == [0, 0, 0]          # 0^n = 0
    assert power([one, one], [1, 128]).tolist() == [one, one]             # 1^n = 1
    assert power([one + 100, DOT.raw_max], [5, 5]).tolist() == [one, one]  # x > 1 is 1
    x = np.arange(one + 1)
    assert np.abs(power(x, 1) - x).max() <= 1                             # x^1 = x, to 1 LSB


def test_divider_accuracy_target():
    assert divider_accuracy(samples=200_000)["max_rel_err"] <= 2 ** -11


def test_power_accuracy_target_every_n():
    fig = power_accuracy()
    assert fig["max_abs_err"] <= 1 / 256
    assert fig["samples"] == 128 * (DOT.one + 1)


def test_mitchell_is_worse():
    assert (power_accuracy(PowerConfig(table_kind="mitchell"), exponents=[8])["max_abs_err"]
            > 10 * power_accuracy(exponents=[8])["max_abs_err"])
    assert log2_accuracy()["max_abs_err"] < 2 ** -14
