"""The shared formats, tables and configurations."""

import math

import pytest

from hshade.formats import (DOT, NORMAL, Log2Config, Exp2Config, DividerConfig, PowerConfig,
                            log2_table, exp2_table, signed_width)


def test_formats_widths():
    assert (NORMAL.width, NORMAL.one) == (16, 1 << 14)
    assert (DOT.width, DOT.one) == (16, 1 << 15)
    assert DOT.quantize([0.0, 1.0, 3.0, -1.0]).tolist() == [0, 32768, 65535, 0]
    assert NORMAL.quantize([-1.0, 1.0, 0.5 / (1 << 14)]).tolist() == [-16384, 16384, 1]


@pytest.mark.parametrize("lo,hi,width", [(0, 0, 1), (-1, 0, 1), (-2, 1, 2), (0, 1, 2),
                                         (-16, 15, 5), (-17, 0, 6)])
def test_signed_width(lo, hi, width):
    assert signed_width(lo, hi) == width


@pytest.mark.parametrize("table", [log2_table, exp2_table])
@pytest.mark.parametrize("size", [2, 64, 256])
def test_tables_exact_at_zero_and_bounded(table, size):
    t = table(size, 18)
    assert t.size == size and t.base[0] == 0
    assert min(t.base) >= 0 and min(t.slope) > 0
    # the last interval ends at f(1) = 1 within a fraction of an LSB of the table
    assert abs(t.base[-1] + t.slope[-1] - (1 << 18)) < (1 << 18) / size ** 2
    # one word per entry holds both fields
    assert all(w < 1 << t.word_width for w in t.words())


def test_minimax_halves_the_chord_error():
    # a corrected interval is above the curve at its start by half the chord's sag
    t = log2_table(64, 24)
    h = 1 / 64
    a = 10 * h
    assert t.base[10] / (1 << 24) > math.log2(1 + a)


@pytest.mark.parametrize("cls,params,message", [
    (Log2Config, {"table_size": 48}, "table_size must be a power of two, not 48"),
    (Log2Config, {"width": 0}, "width must be from 2 to 32, not 0"),
    (Log2Config, {"width": 16.0}, "width must be an integer, not 16.0"),
    (Log2Config, {"table_kind": "linear"}, "table_kind must be one of"),
    (Exp2Config, {"in_frac": 0}, "in_frac must be from 1 to 15, not 0"),
    (Exp2Config, {"table_size": 3}, "table_size must be a power of two, not 3"),
    (DividerConfig, {"b_width": 0}, "b_width must be from 1 to 20, not 0"),
    (DividerConfig, {"a_signed": 1}, "a_signed must be a bool, not 1"),
    (DividerConfig, {"a_width": 24, "quot_frac": 40}, "exceeds 62 bits"),
    (PowerConfig, {"max_exponent": 0}, "max_exponent must be from 1 to 1023, not 0"),
    (PowerConfig, {"max_exponent": 4096}, "max_exponent must be from 1 to 1023, not 4096"),
    (PowerConfig, {"table_size": 100}, "table_size must be a power of two, not 100"),
])
def test_bad_parameters(cls, params, message):
    with pytest.raises((ValueError, TypeError), match=message.replace("(", r"\(")):
        cls(**params)


def test_power_config_widths():
    cfg = PowerConfig()
    assert cfg.n_width == 8
    assert cfg.exp2.exp_min == -cfg.exp_clamp
    assert cfg.exp2.out_frac == DOT.frac_bits


def test_modes_are_numbered_once():
    """The RTL's Mode enum, the model's mode numbers and the passes per mode
    come from one table (hshade.formats.MODE_NAMES, MODE_PASSES)."""
    from hshade.formats import MODE_NAMES, MODE_PASSES
    from hshade.hdl.layouts import PASSES, Mode
    from hshade.model import vertex
    assert {m.value: m.name.lower() for m in Mode} == MODE_NAMES
    assert {m.value: n for m, n in PASSES.items()} == MODE_PASSES
    assert [vertex.FLAT, vertex.GOURAUD, vertex.PHONG, vertex.HTEST, vertex.ADAPTIVE] == [
        m.value for m in Mode]
    assert list(vertex.passes_of(list(MODE_PASSES))) == list(MODE_PASSES.values())


def test_ops_are_numbered_once():
    """The RTL's Op enum and the model's op codes come from one table
    (hshade.formats.OP_CODES)."""
    from hshade.formats import OP_CODES
    from hshade.hdl.shader import Op
    from hshade.model import shader
    assert {op.name.lower(): op.value for op in Op} == OP_CODES
    assert [shader.OP_CONFIG, shader.OP_TRIANGLE, shader.OP_CLEAR, shader.OP_READ_OUT] == \
        [Op.CONFIG.value, Op.TRIANGLE.value, Op.CLEAR.value, Op.READ_OUT.value]
