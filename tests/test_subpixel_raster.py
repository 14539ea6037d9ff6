"""Subpixel vertices (``RasterConfig.subpixel_bits``): coverage by exact
edge functions at the pixel centres with the top-left rule, the model's
set-up and walker against exact and float64 references, and the RTL set-up
and rasterizer against the model with random gaps and stalls.

Positions are raw fixed point, P = 2^S units to a pixel; the centre of
pixel (x, y) is at ((x + 1/2) P, (y + 1/2) P), so with S >= 1 a centre can
lie on a vertex or on a horizontal edge, and the top half of the rule
decides."""

import numpy as np
import pytest

from hshade.formats import RasterConfig
from hshade.hdl.raster import Rasterizer, TriangleSetup, record_part
from hshade.model.raster import (coverage_exact, fragment_payloads, interpolate_exact,
                                 rasterize, spans_exact)
from hshade.model.setup import pixel_row, record_payload, setup, triangle_payload
from hshade.sim.engines.harness import cosim

from raster_cases import (DEGENERATE, SENTINEL, fan, jittered_grid, on_outline, random_triangles,
                          regular_grid, strictly_inside, tri)

SIZE = 64


def config(bits, size=SIZE):
    return RasterConfig(width=size, height=size, subpixel_bits=bits)


def scaled(tris, bits, *, seed=None, jitter=0.5):
    """``tris`` (whole pixels) in vertex units of ``bits`` subpixel bits,
    each distinct vertex moved by the same random fraction of a pixel
    (below ``jitter``) wherever it appears, so that shared edges stay
    shared; no move if ``seed`` is None."""
    one = 1 << bits
    rng = np.random.default_rng(seed)
    moved = {}

    def move(x, y):
        if (x, y) not in moved:
            d = (0, 0) if seed is None else tuple(
                int(v) for v in rng.integers(-int(jitter * one), int(jitter * one) + 1, 2))
            lo, hi = -2048 * one, 2048 * one - 1
            moved[(x, y)] = (min(max(x * one + d[0], lo), hi), min(max(y * one + d[1], lo), hi))
        return moved[(x, y)]
    out = []
    for t in tris:
        vs = [(*move(int(v["x"]), int(v["y"])), int(v["z"])) for v in t["v"]]
        out.append(triangle_payload(vs, [v["attr"] for v in t["v"]], t["tag"]))
    return out


def random_fractional(n, seed, bits, kind):
    """Random triangles of a kind of :func:`random_triangles`, each vertex
    moved by a random fraction of a pixel (not shared)."""
    rng = np.random.default_rng(seed)
    one = 1 << bits
    out = []
    for t in random_triangles(n, seed, kind):
        vs = [(int(v["x"]) * one + int(rng.integers(0, one)),
               int(v["y"]) * one + int(rng.integers(0, one)), int(v["z"])) for v in t["v"]]
        out.append(triangle_payload(vs, [v["attr"] for v in t["v"]], t["tag"]))
    return out


def centre(x, y, one):
    """The centre of pixel (x, y) in vertex units."""
    return (2 * x + 1) * one // 2, (2 * y + 1) * one // 2


def named_cases(bits):
    """The subpixel cases by name, for ``bits`` >= 1 (P >= 2)."""
    one = 1 << bits
    c = lambda x, y: centre(x, y, one)            # noqa: E731
    p = lambda x, y: (x * one, y * one)           # noqa: E731 -- a pixel corner
    q = one // 4 or 1
    return {
        # every vertex on a pixel centre: edges through rows of centres
        "vertices_on_centres": [tri(c(5, 5), c(20, 5), c(5, 20)), tri(c(20, 5), c(20, 20),
                                                                          c(5, 20))],
        # vertices on pixel corners and edges (the whole-pixel case, scaled)
        "vertices_on_pixel_edges": [tri(p(3, 3), p(30, 4), p(10, 25)),
                                    tri((3 * one, 7 * one + one // 2), p(20, 9), p(8, 30))],
        # the top-left rule's ties: a horizontal top and a horizontal bottom
        # edge through centres, a vertical left and right edge through centres
        "top_edge_on_centres": [tri(c(4, 10), c(14, 10), c(9, 16))],
        "bottom_edge_on_centres": [tri(c(9, 4), c(14, 10), c(4, 10))],
        "left_edge_on_centres": [tri(c(6, 2), c(6, 18), c(16, 10))],
        "right_edge_on_centres": [tri(c(16, 2), c(16, 18), c(6, 10))],
        # two triangles sharing a horizontal edge through centres: each
        # centre on it goes to the one below
        "shared_horizontal_edge": [tri(c(4, 10), c(20, 10), c(12, 3)),
                                   tri(c(20, 10), c(4, 10), c(12, 17))],
        # slivers thinner than a pixel, steep and shallow
        "sliver_subpixel_steep": [tri((10 * one + q, 0), (10 * one + 2 * q, 0),
                                      (10 * one + 3 * q, 40 * one))],
        "sliver_subpixel_shallow": [tri((0, 10 * one + q), (50 * one, 10 * one + 2 * q),
                                        (50 * one, 10 * one + 3 * q))],
        # tiny triangles inside one pixel: one around its centre, one beside it
        "tiny_covers_centre": [tri((c(7, 7)[0] - q, c(7, 7)[1] - q), (c(7, 7)[0] + q, c(7, 7)[1]),
                                   (c(7, 7)[0], c(7, 7)[1] + q))],
        "tiny_covers_no_centre": [tri(p(7, 7), (7 * one + q, 7 * one), (7 * one, 7 * one + q)),
                                  tri((9 * one + 1, 9 * one + 1), (9 * one + 2, 9 * one + 1),
                                      (9 * one + 1, 9 * one + 3))],
        # a vertex exactly on a centre, at the top, middle and bottom
        "vertex_on_centre_top": [tri(c(10, 5), c(20, 15), c(2, 18))],
        "vertex_on_centre_middle": [tri((10 * one, 2 * one), c(20, 9), (6 * one, 20 * one))],
        "vertex_on_centre_bottom": [tri((3 * one + 1, 2 * one), (25 * one, 3 * one), c(12, 15))],
        # the whole coordinate range, fractional
        "limits_subpixel": [tri((-2048 * one, -2048 * one), (2048 * one - 1, 5 * one + 3),
                                (7 * one + 1, 2048 * one - 1))],
        # an edge under a pixel high across the whole range, through one
        # row's centres: dx / dy far beyond a step of 4096, never stepped
        "one_row_edge_across": [tri((-2048 * one, 10 * one + one // 2 - 1),
                                    (2048 * one - 1, 10 * one + one // 2 + 1),
                                    (3 * one, 30 * one))],
        "zero_area_fractional": [tri((one + 1, one + 1), (3 * one + 3, 3 * one + 3),
                                     (5 * one + 5, 5 * one + 5))],
    }


def float_coverage(t, cfg):
    """Coverage from float64 edge functions on the same fixed-point
    vertices (positions / P, centres at +1/2): exact in float64 for these
    magnitudes, the same rule."""
    one = cfg.subpixel_one
    v = [(float(p["x"]) / one, float(p["y"]) / one) for p in t["v"]]
    area = (v[1][0] - v[0][0]) * (v[2][1] - v[0][1]) - (v[2][0] - v[0][0]) * (v[1][1] - v[0][1])
    if area == 0:
        return set()
    if area < 0:
        v = [v[0], v[2], v[1]]
    py, px = np.mgrid[0:cfg.height, 0:cfg.width]
    cx, cy = px + 0.5, py + 0.5
    inside = np.ones(px.shape, bool)
    for i in range(3):
        (ax, ay), (bx, by) = v[i], v[(i + 1) % 3]
        e = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        owns = by < ay or (by == ay and bx > ax)
        inside &= (e > 0) | ((e == 0) & owns)
    return set(zip(px[inside].tolist(), py[inside].tolist()))


def model_coverage(t, cfg):
    frags, _ = rasterize([t], cfg)
    return set(zip(frags[:, 0].tolist(), frags[:, 1].tolist()))


# -- the model: coverage ---------------------------------------------------------

def test_pixel_row_is_the_first_centre_at_or_below():
    """pixel_row(y) = ceil(y / P - 1/2), exhaustively over a few pixels of
    every subpixel position, for every S."""
    for bits in range(0, 9):
        cfg = config(bits)
        one = cfg.subpixel_one
        for y in range(-3 * one, 3 * one):
            row = pixel_row(cfg, y)
            assert (2 * row + 1) * one >= 2 * y > (2 * row - 1) * one, (bits, y)


@pytest.mark.parametrize("bits", [1, 2, 4, 8])
def test_named_cases_cover_as_the_edge_functions(bits):
    """Each named case: the model's pixels are the exact edge functions',
    the row solver's and the float64 edge functions' on the same vertices;
    the cases that must cover something do."""
    cfg = config(bits)
    for name, tris in named_cases(bits).items():
        for t in tris:
            want = set(zip(*(a.tolist() for a in coverage_exact(t, cfg))))
            assert model_coverage(t, cfg) == want == float_coverage(t, cfg), name
            rows = spans_exact(t, cfg)
            assert sum(b - a for a, b in rows.values()) == len(want), name
    cases = named_cases(bits)
    if bits >= 2:            # a quarter pixel is a whole unit
        assert model_coverage(cases["tiny_covers_centre"][0], cfg) == {(7, 7)}
        assert all(not model_coverage(t, cfg) for t in cases["tiny_covers_no_centre"])
    top = model_coverage(cases["top_edge_on_centres"][0], cfg)
    bottom = model_coverage(cases["bottom_edge_on_centres"][0], cfg)
    assert (8, 10) in top and all(y < 10 for _, y in bottom)
    left = model_coverage(cases["left_edge_on_centres"][0], cfg)
    right = model_coverage(cases["right_edge_on_centres"][0], cfg)
    assert (6, 10) in left and all(x < 16 for x, _ in right)


@pytest.mark.parametrize("bits", [1, 4, 8])
@pytest.mark.parametrize("kind", ["small", "thin", "large", "offscreen"])
def test_random_fractional_cover_as_the_edge_functions(bits, kind):
    cfg = config(bits)
    for t in random_fractional(150, 40 + bits, bits, kind):
        want = set(zip(*(a.tolist() for a in coverage_exact(t, cfg))))
        assert model_coverage(t, cfg) == want == float_coverage(t, cfg), t


def test_whole_pixel_positions_scaled_cover_the_same():
    """A whole-pixel triangle scaled to S bits is the same triangle, bit
    for bit, for every S: the area scales by P^2, which the reciprocal's
    normalization takes as a shift, and the numerators and factors by P,
    which the gradients' and the start's shifts take off again."""
    tris = random_triangles(120, 50, "small") + random_triangles(60, 51, "offscreen")
    base, _ = rasterize(tris, config(0))
    for bits in (1, 4, 8):
        frags, _ = rasterize(scaled(tris, bits), config(bits))
        assert np.array_equal(frags, base), bits


@pytest.mark.parametrize("bits", [2, 4, 8])
def test_values_are_the_planes_at_the_centres(bits):
    """Depth and attributes against float64 planes through the fixed-point
    vertices at the centres: within the rounding and the reciprocal's error
    (at most 2 units for these RGB-range triangles)."""
    cfg = config(bits)
    worst = 0.0
    for t in random_fractional(100, 60 + bits, bits, "small"):
        t = triangle_payload([(v["x"], v["y"], v["z"]) for v in t["v"]],
                             [[int(a) % 256 for a in v["attr"]] for v in t["v"]], t["tag"])
        frags, _ = rasterize([t], cfg)
        if len(frags):
            exact = interpolate_exact(t, frags[:, 0], frags[:, 1], cfg)
            worst = max(worst, float(np.abs(frags[:, 3:6] - exact[:, 1:]).max()))
    assert worst <= 2, worst


# -- the model: watertight meshes ------------------------------------------------

def counts(frags, size=SIZE):
    c = np.zeros((size, size), np.int64)
    np.add.at(c, (frags[:, 1], frags[:, 0]), 1)
    return c


@pytest.mark.parametrize("bits", [2, 4, 8])
@pytest.mark.parametrize("mesh", ["jittered", "regular", "regular_on_centres"])
def test_watertight_grid_fractional(bits, mesh):
    """A grid of triangles sharing edges, its vertices moved by shared
    random fractions of a pixel (or the regular grid moved onto pixel
    centres, where every horizontal and vertical edge runs through
    centres): every pixel covered exactly once."""
    if mesh == "jittered":
        # less jitter in whole pixels than the default, so that the fraction
        # added cannot fold a thin triangle over its neighbour
        tris = scaled(jittered_grid(21 + bits, jitter=2), bits, seed=bits)
    elif mesh == "regular":
        tris = scaled(regular_grid(), bits, seed=bits + 10)
    else:
        one = 1 << bits
        tris = [triangle_payload([(v["x"] * one + one // 2, v["y"] * one + one // 2, v["z"])
                                  for v in t["v"]], [v["attr"] for v in t["v"]], t["tag"])
                for t in regular_grid()]
    frags, _ = rasterize(tris, config(bits))
    assert np.all(counts(frags) == 1)


@pytest.mark.parametrize("bits", [4, 8])
@pytest.mark.parametrize("seed", [31, 32])
def test_watertight_fan_fractional(bits, seed):
    """A fan around one vertex, every vertex at a fraction of a pixel: no
    pixel twice, every centre strictly inside the outline once, any other
    covered centre on the outline."""
    tris, poly = fan(seed)
    tris = scaled(tris, bits, seed=seed)
    one = 1 << bits
    centre_moved = {(int(v["x"]), int(v["y"])) for t in tris for v in t["v"]}
    outline = [next(p for p in centre_moved if abs(p[0] - x * one) <= one // 2
                    and abs(p[1] - y * one) <= one // 2) for x, y in poly]
    frags, _ = rasterize(tris, config(bits))
    c = counts(frags)
    py, px = np.mgrid[0:SIZE, 0:SIZE]
    inside = strictly_inside(outline, px, py, one=one)
    assert inside.sum() > 500 and c.max() == 1 and np.all(c[inside] == 1)
    extra = (c == 1) & ~inside
    assert np.all(on_outline(outline, px[extra], py[extra], one=one))


# -- the RTL against the model ---------------------------------------------------

def check_setup_records(tris, cfg, *, name, seed):
    recs = [setup(t, cfg) for t in tris]
    kept = [k for k, r in enumerate(recs) if r is not None]
    expected = [record_payload(recs[k]) for k in kept]
    cosim(TriangleSetup(cfg), tris, expected, name=name, seed=seed, n_outputs=len(expected),
          extra_cycles=60, describe=lambda k: f"triangle {kept[k]} {tris[kept[k]]}",
          part_of=record_part)


def check_rasterizer(tris, cfg, *, name, seed):
    frags, source = rasterize(tris, cfg)
    expected = fragment_payloads(frags)
    return cosim(Rasterizer(width=cfg.width, height=cfg.height, subpixel_bits=cfg.subpixel_bits),
                 tris, expected, name=name, seed=seed, n_outputs=len(expected), extra_cycles=60,
                 describe=lambda k: f"triangle {int(source[k])} {tris[int(source[k])]}")


@pytest.mark.parametrize("bits", [1, 2, 8])
def test_setup_records_fractional(bits):
    """The RTL set-up's records, field by field, for the named cases, the
    degenerate cases scaled and random fractional triangles."""
    cfg = config(bits)
    tris = [t for ts in named_cases(bits).values() for t in ts]
    tris += scaled([t for ts in DEGENERATE.values() for t in ts], bits, seed=bits)
    tris += random_fractional(40, 70, bits, "anywhere") + random_fractional(40, 71, bits, "thin")
    check_setup_records(tris, cfg, name=f"setup_subpixel{bits}", seed=bits)


@pytest.mark.parametrize("bits", [1, 4])
def test_rasterizer_fractional(bits):
    """The RTL rasterizer's fragments with random gaps and stalls: every
    named case followed by a sentinel, random fractional triangles of every
    kind."""
    cfg = config(bits)
    sentinel = scaled([SENTINEL], bits)[0]
    tris = []
    for ts in named_cases(bits).values():
        tris += ts + [sentinel]
    for kind, seed in (("small", 80), ("thin", 81), ("offscreen", 82), ("anywhere", 83)):
        tris += random_fractional(15, seed + bits, bits, kind)
    check_rasterizer(tris, cfg, name=f"raster_subpixel{bits}", seed=bits)


def test_rasterizer_fractional_watertight():
    """The jittered grid at 4 subpixel bits through the RTL: every pixel
    exactly once, as in the model."""
    cfg = config(4)
    tris = scaled(jittered_grid(23, jitter=2), 4, seed=5)
    run = check_rasterizer(tris, cfg, name="raster_subpixel_grid", seed=6)
    xy = np.array([[o["x"], o["y"]] for o in run.outputs], np.int64)
    assert np.all(counts(xy) == 1)


@pytest.mark.parametrize("bits", [1, 4, 8])
def test_fast_model_is_the_model(bits):
    """The vectorized set-up and walker (model/fast.py) against the
    per-triangle model, with fractional vertices: records and fragments."""
    from hshade.model.fast import records, rasterize_many, setup_many
    cfg = config(bits)
    tris = [t for ts in named_cases(bits).values() for t in ts]
    for kind, seed in (("small", 90), ("thin", 91), ("offscreen", 92), ("anywhere", 93)):
        tris += random_fractional(60, seed + bits, bits, kind)
    for origin in ((0, 0), (40, 17)):
        assert records(setup_many(tris, cfg, origin)) == [setup(t, cfg, origin) for t in tris]
        frags, source = rasterize_many(tris, cfg, origin)
        want, want_source = rasterize(tris, cfg, origin)
        assert np.array_equal(frags, want) and np.array_equal(source, want_source)
