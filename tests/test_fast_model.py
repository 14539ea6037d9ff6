"""The vectorized model (:mod:`hshade.model.fast`) against the per-triangle
one (:mod:`hshade.model.setup`, :mod:`hshade.model.raster`): the same
records and fragments, bit for bit, on the named degenerate cases, random
triangles of every kind, meshes and the raster accuracy set, on several
viewports and precisions; and each block against its scalar twin at its own
boundary, so that a mismatch names the block."""

import itertools

import numpy as np
import pytest

from hshade.formats import RasterConfig, RASTER_CHANNELS
from hshade.model import fast
from hshade.model.raster import accuracy_set, raw_values, rasterize, spans
from hshade.model.setup import (Edge, _exact_floor, anchor_vertices, edge_start, reciprocal,
                                setup, sort_vertices, start_value, triangle_payload,
                                vertex_channels)

from raster_cases import (DEGENERATE, SENTINEL, fan, jittered_grid, random_triangles,
                          regular_grid, squares, tri)


#: The viewports and precisions compared: the default, a small viewport
#: with a narrow tag, a coarse interpolator, a viewport not a power of two,
#: block-RAM divider tables (no dividend offset) and the largest viewport.
CONFIGS = {
    "default": RasterConfig(),
    "16x16_tag4": RasterConfig(width=16, height=16, tag_width=4),
    "attr_frac8": RasterConfig(attr_frac=8),
    "40x24": RasterConfig(width=40, height=24),
    "table128": RasterConfig(table_size=128),
    "1024": RasterConfig(width=1024, height=1024, tag_width=3),
}


def viewport_border(cfg):
    """Triangles at the viewport's border: one pixel in each corner, just
    inside and just outside each side, edges on x = 0, x = width, y = 0 and
    y = height, and a triangle larger than the viewport."""
    w, h = cfg.width, cfg.height
    tris = []
    for cx, cy in ((0, 0), (w - 1, 0), (0, h - 1), (w - 1, h - 1)):
        tris.append(tri((cx, cy), (cx + 2, cy), (cx, cy + 2)))            # one pixel
        tris.append(tri((cx - 1, cy - 1), (cx + 1, cy - 1), (cx - 1, cy + 1)))
    for d in (-1, 0, 1):
        tris += [tri((d, 0), (d, h), (d - 5, h // 2)), tri((d, 0), (d, h), (d + 5, h // 2)),
                 tri((w + d, 0), (w + d, h), (w + d - 5, h // 2)),
                 tri((w + d, 0), (w + d, h), (w + d + 5, h // 2)),
                 tri((0, d), (w, d), (w // 2, d - 5)), tri((0, d), (w, d), (w // 2, d + 5)),
                 tri((0, h + d), (w, h + d), (w // 2, h + d - 5)),
                 tri((0, h + d), (w, h + d), (w // 2, h + d + 5))]
    tris.append(tri((-3, -3), (min(2 * w + 3, 2047), -3), (-3, min(2 * h + 3, 2047))))
    return tris


def triangle_sets(cfg, *, fragments):
    """name -> triangles for ``cfg``: the degenerate cases (each followed
    by the sentinel), random triangles of every kind, squares, the
    viewport's border, meshes, and (for the records, or on a viewport
    small enough for the reference walker) the raster accuracy set."""
    size = min(cfg.width, cfg.height)
    mask = (1 << cfg.tag_width) - 1
    sets = {"degenerate": [t for case in DEGENERATE.values() for t in case + [SENTINEL]],
            "squares": squares(12), "border": viewport_border(cfg)}
    counts = {"small": 120, "large": 12, "thin": 40, "offscreen": 16, "anywhere": 20}
    for k, (kind, n) in enumerate(counts.items()):
        sets[f"random_{kind}"] = random_triangles(n, 200 + k, kind, size=size)
    if cfg.width <= 64:
        sets["meshes"] = jittered_grid(3) + regular_grid() + fan(4)[0]
    if not fragments or cfg.width * cfg.height <= 64 * 64:
        sets["accuracy"] = [t for _, t in accuracy_set(cfg, count=20)]
    # copies with the tag cut to the tag's width (the cases are shared)
    return {name: [{"v": t["v"], "tag": t["tag"] & mask} for t in tris]
            for name, tris in sets.items()}


def first_mismatch(want, got):
    for k, (w, g) in enumerate(zip(want, got)):
        if w != g:
            return k, w, g
    return None


@pytest.mark.parametrize("name", CONFIGS)
def test_records(name):
    """setup_many gives setup's records (and its Nones) on every set."""
    cfg = CONFIGS[name]
    for label, tris in triangle_sets(cfg, fragments=False).items():
        want = [setup(t, cfg) for t in tris]
        got = fast.records(fast.setup_many(tris, cfg))
        assert len(got) == len(want)
        bad = first_mismatch(want, got)
        assert bad is None, (f"{name} {label}: triangle {bad[0]} {tris[bad[0]]}: "
                             f"setup {bad[1]}, setup_many {bad[2]}")
        if label == "degenerate":
            assert None in want and any(w is not None for w in want)


@pytest.mark.parametrize("name", [n for n in CONFIGS if n != "1024"])
def test_fragments(name):
    """rasterize_many gives rasterize's fragments, in its order, and their
    triangles, on every set."""
    cfg = CONFIGS[name]
    sets = triangle_sets(cfg, fragments=True)
    tris = [t for ts in sets.values() for t in ts]
    labels = [f"{label} {k}" for label, ts in sets.items() for k in range(len(ts))]
    want, want_src = rasterize(tris, cfg)
    got, got_src = fast.rasterize_many(tris, cfg)
    assert len(got) > 10000
    n = min(len(got), len(want))
    rows = np.flatnonzero((got[:n] != want[:n]).any(axis=1) | (got_src[:n] != want_src[:n]))
    if len(rows):
        r = rows[0]
        pytest.fail(f"{name}: fragment {r}, of triangle {labels[want_src[r]]} "
                    f"{tris[want_src[r]]}: rasterize {want[r].tolist()}, rasterize_many "
                    f"{got[r].tolist()} (of {labels[got_src[r]]})")
    assert len(got) == len(want), f"{name}: {len(got)} fragments, {len(want)} expected"
    assert got.dtype == want.dtype and got_src.dtype == want_src.dtype


@pytest.mark.parametrize("case", DEGENERATE)
def test_degenerate(case):
    """Each named degenerate case, followed by the sentinel: the same
    records (and Nones) and fragments."""
    cfg = RasterConfig()
    tris = DEGENERATE[case] + [SENTINEL]
    assert fast.records(fast.setup_many(tris, cfg)) == [setup(t, cfg) for t in tris]
    for got, want in zip(fast.rasterize_many(tris, cfg), rasterize(tris, cfg)):
        np.testing.assert_array_equal(got, want)


def test_fragments_largest_viewport():
    """1024 x 1024, on triangles near the far corner, slivers across it and
    random ones of moderate size."""
    cfg = CONFIGS["1024"]
    tris = [tri((1000, 990), (1030, 1010), (1005, 1040)),
            tri((-5, 1021), (1100, 1023), (3, 1024)),
            tri((1022, -20), (1023, 1100), (1024, -30)), tri((500, 500), (540, 530), (520, 560))]
    tris += random_triangles(60, 9, "small", size=1024) + random_triangles(30, 10, "thin",
                                                                             size=1024)
    tris = [{"v": t["v"], "tag": t["tag"] & 7} for t in tris]
    want, want_src = rasterize(tris, cfg)
    got, got_src = fast.rasterize_many(tris, cfg)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(got_src, want_src)


def test_empty_and_arrays_input():
    """No triangles give rasterize's empty arrays; a TriangleArrays gives
    the same as the dicts it holds."""
    cfg = RasterConfig()
    for a, b in zip(fast.rasterize_many([], cfg), rasterize([], cfg)):
        assert a.shape == b.shape and a.dtype == b.dtype
    assert fast.records(fast.setup_many([], cfg)) == []
    tris = random_triangles(30, 5, "large")
    arrays = fast.TriangleArrays(
        xy=np.array([[(v["x"], v["y"]) for v in t["v"]] for t in tris]),
        chan=np.array([[vertex_channels(v) for v in t["v"]] for t in tris]),
        tag=np.array([t["tag"] for t in tris]))
    for a, b in zip(fast.rasterize_many(arrays, cfg), fast.rasterize_many(tris, cfg)):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("field,value", [("x", 2048), ("y", -2049), ("z", -1), ("z", 65536),
                                         ("attr", [32768, 0, 0])])
def test_out_of_range_rejected(field, value):
    """A value outside its format, where int64 would no longer mirror the
    set-up's Python integers, is a ValueError naming the triangle."""
    tris = random_triangles(3, 6, "small")
    tris[2]["v"][1][field] = value
    with pytest.raises(ValueError, match="triangle 2"):
        fast.setup_many(tris)


# -- the blocks, each at its own boundary -------------------------------------

def test_sort_vertices_many():
    """Every order of three y values, with every tie."""
    tris = [triangle_payload([(k, y, 0) for k, y in enumerate(ys)],
                             [(k, 0, 0) for k in range(3)])
            for ys in itertools.product(range(3), repeat=3)]
    xy, chan = fast.sort_vertices_many(fast.triangle_arrays(tris))
    for t, ref in enumerate(tris):
        want = [(v["x"], v["y"]) + vertex_channels(v) for v in sort_vertices(ref)]
        got = [tuple(xy[t, k].tolist()) + tuple(chan[t, k].tolist()) for k in range(3)]
        assert got == want, f"{ref}: sort_vertices {want}, sort_vertices_many {got}"


def test_exact_floor_many():
    """Quotients one off either way are corrected as _exact_floor does;
    two off is an error in both."""
    rng = np.random.default_rng(1)
    cfg = RasterConfig()
    a = rng.integers(-(1 << 23), 1 << 23, 2000)
    b = rng.integers(1, 4096, 2000)
    for off in (-1, 0, 1):
        q, r = fast.exact_floor_many(a // b + off, a, b)
        want = [_exact_floor(cfg, int(qq), int(aa), int(bb))
                for qq, aa, bb in zip(a // b + off, a, b)]
        assert list(zip(q.tolist(), r.tolist())) == want
    for off in (-2, 2):
        with pytest.raises(AssertionError, match="more than one off"):
            _exact_floor(cfg, int(a[0] // b[0] + off), int(a[0]), int(b[0]))
        with pytest.raises(AssertionError, match="more than one off"):
            fast.exact_floor_many(a // b + np.where(np.arange(2000) == 7, off, 0), a, b)


def _edge_tuple(e):
    return (e.x, e.err, e.step, e.inc, e.den)


@pytest.mark.parametrize("name", ["default", "16x16_tag4", "table128"])
def test_edge_start_many(name):
    """Edges starting above, at and below the first row and at and past the
    last, of every slope, horizontal ones (dy = 0) and the longest."""
    cfg = CONFIGS[name]
    h = cfg.height
    rng = np.random.default_rng(2)
    grid = list(itertools.product((-7, 0, 5), (-2048, -40, -1, 0, 1, h - 1, h, h + 3),
                                  (-4095, -33, -1, 0, 1, 2, 17, 4095), (0, 1, 2, 3, 40, 4095)))
    cases = [c for c in grid if -2048 <= c[1] + c[3] <= 2047 and -2048 <= c[0] + c[2] <= 2047]
    n = 1500
    y_top = rng.integers(-2048, 2048, n)
    dy = np.minimum(rng.integers(0, 4096, n), 2047 - y_top)
    x_top = rng.integers(-2048, 2048, n)
    dx = rng.integers(-2048, 2048, n) - x_top // 2
    cases += list(zip(x_top.tolist(), y_top.tolist(), dx.tolist(), dy.tolist()))
    x_top, y_top, dx, dy = (np.array(c, np.int64) for c in zip(*cases))
    got = fast.edge_start_many(cfg, x_top, y_top, dx, dy)
    for k, c in enumerate(cases):
        want = _edge_tuple(edge_start(cfg, *c))
        assert tuple(got[k].tolist()) == want, f"edge {c}: edge_start {want}, " \
                                               f"edge_start_many {got[k].tolist()}"
    assert (got[:, 4] == 0).any() and (got[:, 4] > 0).any()


@pytest.mark.parametrize("name", ["default", "table128"])
def test_reciprocal_many(name):
    """Every area below 2^12, both signs, each power of two and its
    neighbours up to the largest area, and random ones; both branches (a
    quotient halved or not) are taken."""
    cfg = CONFIGS[name]
    rng = np.random.default_rng(3)
    small = np.arange(1, 1 << 12)
    powers = np.array([(1 << p) + d for p in range(12, 25) for d in (-1, 0, 1)])
    areas = np.concatenate([small, -small[::7], powers, -powers,
                            rng.integers(1, 4095 * 4095 * 2, 1000)])
    recip, shift = fast.reciprocal_many(cfg, areas)
    want = [reciprocal(cfg, int(a)) for a in areas]
    got = list(zip(recip.tolist(), shift.tolist()))
    bad = first_mismatch(want, got)
    assert bad is None, f"area {areas[bad[0]]}: reciprocal {bad[1]}, reciprocal_many {bad[2]}"
    msb = np.array([abs(int(a)).bit_length() - 1 for a in areas])
    halved = shift != msb - (cfg.AREA_NORM_BITS - 1)
    # with the default precision's dividend offset no quotient needs halving
    assert not halved.all() and halved.any() == (cfg.recip_dividend == 1 << cfg.RECIP_SCALE)


def test_anchor_vertices_many():
    """Every pattern of three values 0..2, with every tie."""
    patterns = np.array(list(itertools.product(range(3), repeat=3)))
    lo, hi = fast.anchor_vertices_many(patterns)
    assert list(zip(lo.tolist(), hi.tolist())) == [anchor_vertices(tuple(p))
                                                   for p in patterns.tolist()]


@pytest.mark.parametrize("name", ["default", "attr_frac8"])
def test_gradients_many(name):
    """The gradients, modulo 2^interp.width, are the records' dx and dy,
    on triangles of every kind and size (each area's normalization
    shift)."""
    cfg = CONFIGS[name]
    tris = [t for kind in ("small", "large", "thin", "offscreen", "anywhere")
            for t in random_triangles(60, 300, kind)]
    recs = [setup(t, cfg) for t in tris]
    keep = [k for k, r in enumerate(recs) if r is not None]
    arrays = fast.triangle_arrays([tris[k] for k in keep])
    xy, chan = fast.sort_vertices_many(arrays)
    area2 = ((xy[:, 1, 0] - xy[:, 0, 0]) * (xy[:, 2, 1] - xy[:, 0, 1])
             - (xy[:, 2, 0] - xy[:, 0, 0]) * (xy[:, 1, 1] - xy[:, 0, 1]))
    grad_x, grad_y = fast.gradients_many(cfg, xy, chan, area2)
    mask = (1 << cfg.interp.width) - 1
    for row, k in enumerate(keep):
        want = [(c.dx, c.dy) for c in recs[k].channels]
        got = list(zip((grad_x[row] & mask).tolist(), (grad_y[row] & mask).tolist()))
        assert got == want, f"triangle {tris[k]}: setup {want}, gradients_many {got}"


@pytest.mark.parametrize("name", ["default", "attr_frac8"])
def test_start_value_many(name):
    """Random channel values (with ties), vertices over the coordinate
    range, first rows and gradients over their whole ranges."""
    cfg = CONFIGS[name]
    rng = np.random.default_rng(4)
    n = 3000
    values = np.where(rng.random((n, 3)) < 0.3, 5, rng.integers(-32768, 65536, (n, 3)))
    points = rng.integers(-2048, 2048, (n, 3, 2))
    y_start = rng.integers(0, cfg.height, n)
    grads = rng.integers(0, 1 << (cfg.interp.width + 1), (2, n))
    got = fast.start_value_many(cfg, values[:, None, :], points, y_start, grads[0][:, None],
                                grads[1][:, None])[:, 0]
    for k in range(n):
        want = start_value(cfg, tuple(values[k].tolist()),
                           [tuple(p) for p in points[k].tolist()], int(y_start[k]),
                           int(grads[0, k]), int(grads[1, k]))
        assert int(got[k]) == want, f"start_value {want}, start_value_many {got[k]} at {k}"


def _edges_of(tris, cfg):
    return [e for t in tris if (r := setup(t, cfg)) is not None for e in r.edges]


def test_advance_many():
    """Every edge of random triangles (and the edge with no visible row)
    advanced 0..80 rows in closed form, against Edge.advance row by row."""
    cfg = RasterConfig()
    edges = _edges_of(random_triangles(40, 5, "small") + random_triangles(40, 6, "thin")
                      + random_triangles(20, 7, "anywhere"), cfg) + [Edge()]
    arr = np.array([_edge_tuple(e) for e in edges], np.int64)
    steps = np.arange(81)
    got = fast.advance_many(arr[:, None, :], steps[None, :])
    for k, e in enumerate(edges):
        for s in steps:
            assert tuple(got[k, s].tolist()) == _edge_tuple(e), f"edge {edges[k]} row {s}"
            e = e.advance()


@pytest.mark.parametrize("name", ["default", "40x24"])
def test_spans_many(name):
    """The walker's rows, each triangle's from spans, in order."""
    cfg = CONFIGS[name]
    sets = triangle_sets(cfg, fragments=True)
    tris = [t for ts in sets.values() for t in ts]
    want = [(k, y, xs, xe) for k, t in enumerate(tris) if (r := setup(t, cfg)) is not None
            for y, xs, xe in spans(r, cfg)]
    sp = fast.spans_many(fast.setup_many(tris, cfg), cfg)
    got = list(zip(sp.tri.tolist(), sp.y.tolist(), sp.xs.tolist(), sp.xe.tolist()))
    assert len(got) == len(want)
    bad = first_mismatch(want, got)
    assert bad is None, f"row {bad[0]}: spans {bad[1]}, spans_many {bad[2]}"


@pytest.mark.parametrize("name", ["default", "attr_frac8"])
def test_raw_values_many(name):
    """The interpolators' raw values at pixels all over the viewport, on
    and off each triangle (where they wrap)."""
    cfg = CONFIGS[name]
    tris = random_triangles(40, 8, "large") + random_triangles(40, 9, "thin")
    arrays = fast.setup_many(tris, cfg)
    rng = np.random.default_rng(5)
    for t, rec in enumerate(fast.records(arrays)):
        if rec is None:
            continue
        x, y = rng.integers(0, cfg.width, 50), rng.integers(0, cfg.height, 50)
        got = fast.raw_values_many(arrays, np.full(50, t), x, y, cfg)
        assert got.shape == (50, RASTER_CHANNELS)
        np.testing.assert_array_equal(got, raw_values(rec, x, y, cfg), err_msg=f"triangle {t}")
