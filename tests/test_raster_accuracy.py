"""The rasterizer's interpolation error over the stated set of triangles
(``hshade accuracy --raster``, docs/raster.md): the documented figures hold,
and the figures the measurement reports can be reproduced."""

import numpy as np
import pytest

from hshade.formats import RasterConfig
from hshade.model.raster import (ACCURACY_KINDS, STEEP_EXAMPLE, accuracy_set, error_bound,
                                 interpolate_exact, raster_error_figures, raw_values,
                                 reciprocal_error, reciprocal_error_range, triangle_error,
                                 viewport_errors, walk)
from hshade.model.setup import reciprocal, setup
from hshade.sim.cli import _format_accuracy, main


#: docs/raster.md, "Accuracy": the largest error before rounding over the
#: stated set, in output LSBs, per viewport, tables and kind.
TABLES_256 = (("table_size", 256), ("log_frac", 20))
DOCUMENTED = {
    (64, 64, ()): {"depth": 1.14, "attr": 1.14, "rgb": 0.021, "normal": 0.57},
    (320, 240, ()): {"depth": 1.14, "attr": 1.14, "rgb": 0.024, "normal": 0.57},
    (1024, 1024, ()): {"depth": 1.14, "attr": 1.14, "rgb": 0.024, "normal": 0.57},
    (1024, 1024, TABLES_256): {"depth": 0.31, "attr": 0.31, "rgb": 0.025, "normal": 0.16},
}
#: docs/raster.md: the bound for any triangle, per viewport, tables and kind.
DOCUMENTED_BOUND = {
    (64, 64, ()): {"depth": 1.17, "rgb": 0.037, "normal": 0.60},
    (320, 240, ()): {"depth": 1.17, "rgb": 0.040, "normal": 0.61},
    (1024, 1024, ()): {"depth": 1.18, "rgb": 0.052, "normal": 0.62},
    (1024, 1024, TABLES_256): {"depth": 0.36, "rgb": 0.049, "normal": 0.21},
}
#: docs/raster.md: the reciprocal's relative error over every area, per
#: tables.
DOCUMENTED_RECIPROCAL = {(): (-3.45e-5, 3.36e-5), TABLES_256: (-6.02e-6, 9.41e-6)}
#: The random and steep triangles per viewport here (the documented run has
#: 400 of each; the largest errors come from the groups that do not depend
#: on the count, so this smaller set reaches the same figures).
COUNT = 16


def _last_digit(figure):
    """The unit of a documented figure's last digit (0.01, or 0.001 below
    0.1)."""
    return 0.001 if figure < 0.1 else 0.01


@pytest.fixture(scope="module", params=list(DOCUMENTED),
                ids=lambda v: f"{v[0]}x{v[1]}" + ("-256" if v[2] else ""))
def measured(request):
    width, height, tables = request.param
    cfg = RasterConfig(width=width, height=height, **dict(tables))
    return request.param, cfg, viewport_errors(cfg, count=COUNT)


def test_documented_figures_hold(measured):
    """Every kind's largest error is at most the documented figure (and
    within its last digit of it), at most the bound for any triangle, and
    after rounding at most 0.5 more; coverage is exact."""
    key, cfg, fig = measured
    bound = error_bound(cfg)
    assert fig["coverage_mismatches"] == 0
    for kind, want in DOCUMENTED[key].items():
        got = fig["kinds"][kind]["max_err_lsb"]
        assert want - _last_digit(want) < got <= want, (kind, got, want)
        assert got <= bound[kind], (kind, got, bound[kind])
        assert fig["kinds"][kind]["max_out_err_lsb"] <= got + 0.5


def test_documented_bounds(measured):
    """The documented bound is the computed one, rounded up."""
    key, cfg, _ = measured
    bound = error_bound(cfg)
    for kind, want in DOCUMENTED_BOUND[key].items():
        assert want - _last_digit(want) < bound[kind] <= want, (kind, bound[kind], want)


def test_set_contains_every_group_and_the_example():
    """The stated set: the named steep example (on the 64 x 64 viewport, as
    given), and each group with the triangles its count asks for."""
    tris = accuracy_set(RasterConfig(), count=COUNT)
    labels = dict(tris)
    example = labels["example 0"]
    assert example is STEEP_EXAMPLE
    assert [(v["x"], v["y"], v["z"]) for v in example["v"]] == [
        (34, 31, 65535), (52, 28, 0), (41, 37, 65535)]
    groups = {label.split()[0] for label, _ in tris}
    assert groups == {"example", "random", "limits", "steep", "sweep", "reciprocal"}
    assert sum(label.startswith("random ") for label, _ in tris) == COUNT
    assert sum(label.startswith("steep ") for label, _ in tris) == COUNT
    corners = {(v["x"], v["y"]) for label, t in tris if label.startswith("limits ")
               for v in t["v"]}
    assert {(-2048, -2048), (2047, -2048), (-2048, 2047), (2047, 2047)} <= corners


def test_smaller_count_is_a_subset():
    """A smaller count's set is part of a larger one's, so its figures are
    at most the larger run's."""
    small = accuracy_set(RasterConfig(), count=4)
    large = dict(accuracy_set(RasterConfig(), count=8))
    assert all(large[label] == tri for label, tri in small)


def test_steep_example_error():
    """The example's depth error before rounding, from the reciprocal's
    error times half the depth range: 0.77 LSB at pixel (40, 36)."""
    res = triangle_error(STEEP_EXAMPLE, RasterConfig())
    assert res["kinds"]["depth"]["pixel"] == [40, 36]
    assert res["kinds"]["depth"]["err"] == pytest.approx(0.77, abs=0.005)


def test_worst_triangle_reproduces_its_error(measured):
    """The reported worst triangle of each kind gives the reported error
    again, and it is the largest over every covered pixel, not only over
    the spans' ends."""
    _, cfg, fig = measured
    for kind, (c, _, _) in ACCURACY_KINDS.items():
        worst = fig["kinds"][kind]["worst"]
        res = triangle_error(worst["triangle"], cfg)
        assert res["kinds"][kind]["err"] == fig["kinds"][kind]["max_err_lsb"]
        assert res["kinds"][kind]["pixel"] == worst["pixel"]
        frags = walk(setup(worst["triangle"], cfg), cfg)
        x, y = frags[:, 0], frags[:, 1]
        raw = raw_values(setup(worst["triangle"], cfg), x, y, cfg)[:, c] / (1 << cfg.attr_frac)
        every = np.abs(raw - interpolate_exact(worst["triangle"], x, y)[:, c]).max()
        assert every == pytest.approx(fig["kinds"][kind]["max_err_lsb"], abs=1e-9)


def test_reciprocal_error_matches_setup():
    """The vectorized reciprocal error is the set-up's reciprocal's, on
    areas across the normalization (exact shifts, truncation, powers of
    two)."""
    cfg = RasterConfig()
    rng = np.random.default_rng(5)
    areas = np.concatenate([rng.integers(1, 4095 ** 2, 200),
                            [1, 2, 3, (1 << 19) - 1, 1 << 19, (1 << 20) - 1, 1 << 20,
                             (1 << 20) + 1, 1 << 23, 4095 ** 2]])
    got = reciprocal_error(areas, cfg)
    for area, eps in zip(areas.tolist(), got):
        r, shift = reciprocal(cfg, area)
        assert eps == pytest.approx(r * area / 2.0 ** (37 + shift) - 1, abs=1e-15), area


@pytest.mark.parametrize("tables", list(DOCUMENTED_RECIPROCAL), ids=["64", "256"])
def test_reciprocal_error_range_documented(tables):
    """The documented range, rounded outwards in its last digit."""
    lo, hi = reciprocal_error_range(RasterConfig(**dict(tables)))
    want_lo, want_hi = DOCUMENTED_RECIPROCAL[tables]
    digit = 1e-7 if tables == () else 1e-8
    assert want_lo <= lo < want_lo + digit and want_hi - digit < hi <= want_hi, (lo, hi)


def test_cli_table_and_usage():
    """The table names each viewport's worst triangles; --count and
    --param without --raster, or a negative count, are usage errors."""
    figures = raster_error_figures(count=2, viewports=((64, 64),))
    text = _format_accuracy(figures)
    for kind, fig in figures["viewports"][0]["kinds"].items():
        assert fig["worst"]["label"] in text and kind in text
    assert main(["accuracy", "--count", "3"]) == 2
    assert main(["accuracy", "--param", "table_size=256"]) == 2
    assert main(["accuracy", "--raster", "--count", "-1"]) == 2
