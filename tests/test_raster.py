"""The rasterizer (set-up and span walker), RTL against model, bit for bit.

* set-up records for every named degenerate case and thousands of random
  triangles;
* fragment streams (order, x, y, z, attributes, tag) and the final depth
  and colour buffers after a depth unit, for every named degenerate case
  (each followed by a sentinel triangle, within a bound on the cycles) and
  520 random triangles of five kinds, with random input gaps and output
  stalls;
* the model's coverage against exact edge functions (and the float64 ideal
  renderer's), its interpolation error, and the divider corrections'
  margins over their whole domains;
* watertightness: a jittered grid, a regular grid and fans cover each pixel
  exactly once, in the model and in the RTL;
* cycles: no idle cycle between spans, rows or triangles; the 10 x 10
  square at one fragment per cycle and at the light unit's rate.
"""

from fractions import Fraction
import itertools
import math
import re

import numpy as np
import pytest
from amaranth.back import rtlil
from amaranth.hdl import Module, Signal
from amaranth.lib import stream, wiring
from amaranth.lib.wiring import In, Out
from amaranth.sim import Simulator

from hshade.formats import DepthConfig, RasterConfig
from hshade.hdl.depth import DepthCommand, DepthUnit, frame_layout
from hshade.hdl.pipeline import CheckInvariants, load_ahead
from hshade.hdl.raster import (WALKER_LATENCY, WALKER_STEPS, Rasterizer, SpanWalker,
                               TriangleSetup, fragment_layout, record_part, screen_triangle_layout)
from hshade.model.depth import DepthBuffers, depth_test, frame_payloads
from hshade.model.raster import (coverage_exact, fragment_payloads, raster_accuracy, rasterize,
                                 spans_exact, walk)
from hshade.model.setup import (Edge, anchor_vertices, approx_quotient, edge_start, pixel_row,
                                record_payload,
                                setup, start_value)
from hshade.sim.cli import main
from hshade.sim.engines.harness import CosimMismatch, cosim, field_differences, run_stream
from hshade.sim.flow.verilog import lint

from raster_cases import (DEGENERATE, SENTINEL, check_frame, fan, jittered_grid, random_triangles,
                          on_outline, read_out, regular_grid, squares, strictly_inside, tri)


class RasterDepth(wiring.Component):
    """Test bench top: the rasterizer, its fragments also into a depth unit
    (colour: each attribute's low byte), whose buffers are read out on
    ``frame``. The depth unit's output is dropped: it only holds the final
    buffers here (test_depth.py checks its stream)."""
    def __init__(self, size):
        self.rcfg = RasterConfig(width=size, height=size)
        self.cfg = DepthConfig(width=size, height=size)
        super().__init__({
            "i": In(stream.Signature(screen_triangle_layout(self.rcfg))),
            "o": Out(stream.Signature(fragment_layout(self.rcfg))),
            "cmd": In(stream.Signature(DepthCommand)),
            "frame": Out(stream.Signature(frame_layout(self.cfg))),
            "written": Out(self.cfg.count_width),
            "busy": Out(1),
        })

    def elaborate(self, platform):
        m = Module()
        m.submodules.raster = raster = Rasterizer(width=self.rcfg.width, height=self.rcfg.height)
        m.submodules.depth = depth = DepthUnit(width=self.cfg.width, height=self.cfg.height)
        wiring.connect(m, wiring.flipped(self.i), raster.i)
        wiring.connect(m, wiring.flipped(self.cmd), depth.cmd)
        wiring.connect(m, depth.frame, wiring.flipped(self.frame))
        frag, into = raster.o.payload, depth.i.payload
        # a fragment moves when the bench and the depth unit both take it
        m.d.comb += [
            self.o.valid.eq(raster.o.valid & depth.i.ready),
            self.o.payload.eq(frag),
            raster.o.ready.eq(self.o.ready & depth.i.ready),
            depth.i.valid.eq(raster.o.valid & self.o.ready),
            into.x.eq(frag.x), into.y.eq(frag.y), into.z.eq(frag.z),
            depth.o.ready.eq(1),
            self.written.eq(depth.written),
            self.busy.eq(raster.busy | depth.busy),
        ] + [into.rgb[k].eq(frag.attr[k][:8]) for k in range(3)]
        return m


def depth_fragments(frags):
    return [{"x": int(f[0]), "y": int(f[1]), "z": int(f[2]),
             "rgb": [int(a) & 0xFF for a in f[3:6]]} for f in frags]


def check_raster(tris, *, name, size=64, seed=0, gap=0.25, stall=0.25, buffers=True, **kwargs):
    """Cosimulate ``tris`` and compare the fragment stream (and, with
    ``buffers``, the depth unit's final buffers and counter) with the model.
    Returns ``(run, frags)``."""
    cfg = RasterConfig(width=size, height=size)
    frags, source = rasterize(tris, cfg)
    expected = fragment_payloads(frags)

    def describe(k):
        t = int(source[k])
        return f"triangle {t} {tris[t]}"
    common = dict(name=name, seed=seed, gap=gap, stall=stall, n_outputs=len(expected),
                  extra_cycles=kwargs.pop("extra_cycles", 60), describe=describe, **kwargs)
    if not buffers:
        return cosim(Rasterizer(width=size, height=size), tris, expected, **common), frags
    dut = RasterDepth(size)
    model = DepthBuffers(dut.cfg)
    depth_test(depth_fragments(frags), model)
    run = cosim(dut, tris, expected, finish=read_out(dut, seed=seed + 1), **common)
    frame, written = run.finish
    check_frame(name, frame_payloads(model), frame)
    assert written == model.written
    return run, frags


# -- set-up records --------------------------------------------------------

def check_setup(tris, *, name, cfg=RasterConfig(), seed=0, corrupt=None):
    """The set-up's records of ``tris`` against the model's; a mismatch names
    the fields that differ and the part that makes each (``record_part``).
    ``corrupt(expected)``, if given, alters the expectation (to test that)."""
    recs = [setup(t, cfg) for t in tris]
    expected = [record_payload(r) for r in recs if r is not None]
    kept = [k for k, r in enumerate(recs) if r is not None]
    if corrupt is not None:
        corrupt(expected)
    dut = TriangleSetup(cfg)
    cosim(dut, tris, expected, name=name, seed=seed, n_outputs=len(expected), extra_cycles=60,
          describe=lambda k: f"triangle {kept[k]} {tris[kept[k]]}", part_of=record_part)
    return expected


def test_a_record_mismatch_names_its_field_and_part():
    """A record that differs in one field is reported by that field and the
    set-up's part that makes it, not as a diff of the whole record."""
    def corrupt(expected):
        expected[1]["chan"][1]["dy"] ^= 1
    with pytest.raises(CosimMismatch, match=r"item 1 .*chan\[1\]\.dy: RTL \d+, model \d+ "
                                            r"\(made by lanes\._gradient"):
        check_setup(squares(3), name="setup_corrupt", corrupt=corrupt)


@pytest.mark.parametrize("kind", ["small", "thin", "offscreen"])
def test_walker_alone_walks_the_models_records(kind):
    """The walker at its own boundary: the model's records in, with random
    gaps and stalls, the model's fragments out (a mismatch here is the
    walker's, not the set-up's)."""
    cfg = RasterConfig()
    tris = random_triangles(40, 11, kind) + squares(2)
    recs = [record_payload(r) for r in (setup(t, cfg) for t in tris) if r is not None]
    frags, _ = rasterize(tris, cfg)
    cosim(SpanWalker(cfg), recs, fragment_payloads(frags), name=f"walker_{kind}", seed=3,
          gap=0.3, stall=0.3, n_outputs=len(frags), extra_cycles=30)


def test_walker_latency_is_a_cycle_a_step():
    """A record offered to an idle walker: its first fragment valid
    WALKER_LATENCY cycles after it is taken, a cycle for each of
    WALKER_STEPS (the rasterizer's latency adds it to the set-up's)."""
    cfg = RasterConfig()
    tris = squares(1)[:1]
    frags, _ = rasterize(tris, cfg)
    run = cosim(SpanWalker(cfg), [record_payload(setup(tris[0], cfg))], fragment_payloads(frags),
                name="walker_latency", gap=0, stall=0, n_outputs=len(frags))
    assert run.out_cycles[0] - run.in_cycles[0] == SpanWalker.latency == WALKER_LATENCY == 7
    assert WALKER_LATENCY == len(WALKER_STEPS)
    assert Rasterizer.latency == Rasterizer.setup_latency + WALKER_LATENCY


def test_every_record_field_has_a_part():
    fields = {path for path, _, _ in field_differences(
        record_payload(setup(squares(1)[0])), {})}
    assert {record_part(f) is not None for f in fields} == {True}


def test_setup_records_degenerate():
    tris = [t for case in DEGENERATE.values() for t in case]
    check_setup(tris, name="setup_degenerate")


def test_setup_records_random():
    tris = []
    for k, kind in enumerate(("small", "large", "thin", "offscreen", "anywhere")):
        tris += random_triangles(300, 100 + k, kind)
    assert len(check_setup(tris, name="setup_random", seed=1)) > 900


def test_setup_records_largest_viewport():
    """1024 x 1024: the widest rows and columns, triangles over the whole
    coordinate range."""
    cfg = RasterConfig(width=1024, height=1024, tag_width=3)
    tris = random_triangles(400, 7, "anywhere", size=1024) + \
        random_triangles(200, 8, "offscreen", size=1024)
    for t in tris:
        t["tag"] &= 7
    check_setup(tris, name="setup_1024", cfg=cfg, seed=2)


#: Three vertex values in every order and with every tie, 0..2 each.
VALUE_PATTERNS = list(itertools.product(range(3), repeat=3))


def test_anchor_vertices_every_tie():
    """The plane's anchor is the midpoint of an edge: the vertices of the
    smallest and the largest value are two different ones, whatever ties."""
    for values in VALUE_PATTERNS:
        lo, hi = anchor_vertices(values)
        assert lo != hi and values[lo] == min(values) and values[hi] == max(values), values


def test_start_value_is_the_plane_at_the_first_pixel():
    """The start value from the anchor is the plane through the three
    vertices at the centre of pixel (0, y_start), to within the gradients'
    rounding times the distance, for every anchor choice."""
    cfg = RasterConfig()
    one = 1 << cfg.attr_frac
    points = ((-30, -7), (90, 20), (10, 75))       # sorted by y, y_start 0
    for values in VALUE_PATTERNS:
        vals = [1000 * v for v in values]
        area2 = 120 * 82 - 40 * 27
        gx = Fraction((vals[1] - vals[0]) * 82 - (vals[2] - vals[0]) * 27, area2)
        gy = Fraction((vals[2] - vals[0]) * 120 - (vals[1] - vals[0]) * 40, area2)
        exact = vals[0] + gx * (Fraction(1, 2) + 30) + gy * (Fraction(1, 2) + 7)
        mask1 = (1 << (cfg.interp.width + 1)) - 1
        gx_raw, gy_raw = round(gx * one), round(gy * one)
        got = start_value(cfg, vals, points, 0, gx_raw & mask1, gy_raw & mask1)
        got -= (got >> (cfg.interp.width - 1)) << cfg.interp.width      # signed
        assert abs(Fraction(got, one) - exact) <= Fraction(64, one), values


def test_setup_records_value_ties():
    """Every order and tie of each channel's vertex values (so every choice
    of the anchor's two vertices), on triangles of both orientations and
    with two vertices on one row: the RTL's records are the model's."""
    shapes = [((5, 3), (50, 20), (20, 60)), ((50, 3), (5, 20), (40, 60)),
              ((5, 10), (50, 10), (30, 50)), ((-40, 30), (30, -20), (90, 70))]
    tris = []
    for k, (shape, values) in enumerate(itertools.product(shapes, VALUE_PATTERNS)):
        p = np.array(values)
        attrs = np.stack([(p - 1) * 32767, p * 100, (1 - p) * 16384], 1)
        tris.append(tri(*shape, z=tuple(30000 * p + 5000), attrs=attrs.tolist(), tag=k))
    assert len(check_setup(tris, name="setup_value_ties", seed=3)) == len(tris)


# -- degenerate cases, fragments and buffers ------------------------------

@pytest.mark.parametrize("case", DEGENERATE)
def test_degenerate(case):
    tris = DEGENERATE[case] + [SENTINEL]
    run, frags = check_raster(tris, name=case, seed=len(case), buffers=False)
    # the sentinel's fragments came out last: nothing hung before it
    assert run.outputs[-1]["tag"] == SENTINEL["tag"]
    # and at full rate within a bound: the set-up's interval per triangle,
    # a cycle per row walked and per fragment
    cfg = RasterConfig()
    rows = sum(r.y_end - r.y_start for r in (setup(t, cfg) for t in tris) if r is not None)
    fast = run_stream(Rasterizer(), tris, n_outputs=len(frags), name=f"{case}_rate")
    bound = Rasterizer.latency + Rasterizer.initiation_interval * len(tris) + rows + len(frags)
    assert fast.cycles <= bound, (fast.cycles, bound)


def test_degenerate_buffers():
    """All the named cases in one stream into the depth unit: the same
    final buffers and counter as the model's."""
    tris = [t for case in DEGENERATE.values() for t in case + [SENTINEL]]
    check_raster(tris, name="degenerate_buffers", seed=5)


def test_degenerate_expectations():
    """What the model gives the named cases, by hand."""
    cfg = RasterConfig()

    def count(case):
        return len(rasterize(DEGENERATE[case], cfg)[0])
    for case in ("zero_area_diagonal", "collinear_horizontal", "collinear_vertical",
                 "three_equal_vertices", "two_equal_vertices", "no_pixel_centre", "off_left",
                 "off_right", "off_top", "off_bottom", "off_screen_box_overlaps"):
        assert count(case) == 0, case
    assert count("single_pixel") == 2                   # one each
    assert count("limits_enclose_viewport") == 64 * 64
    assert count("limits_half_planes") == 64 * 64
    frags, _ = rasterize(DEGENERATE["single_row"][:1], cfg)
    assert set(frags[:, 1].tolist()) == {10}
    frags, _ = rasterize(DEGENERATE["single_column"][:1], cfg)
    assert set(frags[:, 0].tolist()) == {10}


# -- random triangles ------------------------------------------------------

def test_random_small():
    """432 small triangles (up to 16 pixels across) over the viewport and
    its borders."""
    check_raster(random_triangles(432, 1, "small"), name="random_small", seed=11)


#: With the 432 small ones, 520 random triangles. ``anywhere`` ones mostly
#: miss the viewport or cover it whole (4096 fragments).
@pytest.mark.parametrize("kind,count", [("large", 20), ("thin", 40), ("offscreen", 16),
                                        ("anywhere", 12)])
def test_random_kinds(kind, count):
    check_raster(random_triangles(count, 2, kind), name=f"random_{kind}", seed=12)


def test_random_odd_viewport():
    """A 40 x 24 viewport (not a power of two): scissoring at x = 40, y = 24."""
    tris = random_triangles(60, 3, "offscreen", size=40)
    cfg = RasterConfig(width=40, height=24)
    frags, _ = rasterize(tris, cfg)
    assert frags[:, 0].max() == 39 and frags[:, 1].max() == 23
    run = cosim(Rasterizer(width=40, height=24), tris, fragment_payloads(frags),
                name="odd_viewport", seed=13, n_outputs=len(frags), extra_cycles=60)
    assert len(run.outputs) == len(frags)


def test_largest_viewport():
    """1024 x 1024: triangles near the far corner and slivers across it."""
    cfg = RasterConfig(width=1024, height=1024)
    tris = [tri((1000, 990), (1030, 1010), (1005, 1040)), tri((-5, 1021), (1100, 1023), (3, 1024)),
            tri((1022, -20), (1023, 1100), (1024, -30)), tri((500, 500), (540, 530), (520, 560))]
    frags, _ = rasterize(tris, cfg)
    assert frags[:, 0].max() == 1023 and frags[:, 1].max() == 1023
    cosim(Rasterizer(width=1024, height=1024), tris, fragment_payloads(frags), name="raster_1024",
          seed=14, n_outputs=len(frags), extra_cycles=60)


# -- the model against exact references --------------------------------------

def test_coverage_exact():
    """The walker's pixels are those of exact edge functions with the
    top-left rule, on the pixel grid and row by row."""
    cfg = RasterConfig()
    tris = [t for case in DEGENERATE.values() for t in case]
    for k, kind in enumerate(("small", "large", "thin", "offscreen", "anywhere")):
        tris += random_triangles(300, 200 + k, kind)
    for t in tris:
        rec = setup(t, cfg)
        frags = walk(rec, cfg) if rec is not None else np.zeros((0, 7), np.int64)
        got = list(zip(frags[:, 0].tolist(), frags[:, 1].tolist()))
        x, y = coverage_exact(t, cfg)
        want = sorted(zip(x.tolist(), y.tolist()), key=lambda p: (p[1], p[0]))
        assert got == want, t
        rows = spans_exact(t, cfg)
        assert sum(b - a for a, b in rows.values()) == len(want)


def test_coverage_matches_ideal_renderer():
    """The float64 ideal renderer (model/ideal.py) covers the same pixels."""
    from hshade.model.ideal import _covers
    cfg = RasterConfig()
    py, px = np.mgrid[0:cfg.height, 0:cfg.width]
    for t in random_triangles(300, 5, "large") + random_triangles(300, 6, "thin"):
        xy = np.array([(v["x"], v["y"]) for v in t["v"]])
        inside = _covers(xy[None], np.zeros(px.shape, int), 2 * px + 1, 2 * py + 1)[0]
        x, y = coverage_exact(t, cfg)
        assert set(zip(px[inside].tolist(), py[inside].tolist())) == set(zip(x.tolist(), y.tolist()))


def exact_edge(cfg, x_top, y_top, dx, dy, y):
    """The first pixel on or right of an edge at row ``y``, ceil(x_edge / P
    - 1/2) at the row's centre, and its error term, floor(e / 2P) of the
    exact e = 2 P dy x - N (0 <= e < 2 P dy) with N / (2 P dy) the edge's
    position in pixels less 1/2 (vertex units, P to a pixel)."""
    one = cfg.subpixel_one
    numer = dy * (2 * x_top - one) + ((2 * y + 1) * one - 2 * y_top) * dx
    x = -((-numer) // (2 * one * dy))
    assert x - Fraction(numer, 2 * one * dy) == math.ceil(
        (Fraction(x_top) + Fraction((2 * y + 1) * one - 2 * y_top, 2) * Fraction(dx, dy))
        / one - Fraction(1, 2)) - Fraction(numer, 2 * one * dy)
    return x, (2 * one * dy * x - numer) // (2 * one)


@pytest.mark.parametrize("bits", [0, 1, 4, 8])
def test_edge_start_exact(bits):
    """An edge's start state at its first visible row, for edges starting
    above the viewport (rows skipped) or in it, at every subpixel
    position."""
    cfg = RasterConfig(width=1024, height=1024, subpixel_bits=bits)
    one = cfg.subpixel_one
    rng = np.random.default_rng(9 + bits)
    for _ in range(3000):
        dy = int(rng.integers(1, cfg.span + 1))
        dx = int(rng.integers(-cfg.span, cfg.span + 1))
        y_top = int(rng.integers(max(cfg.screen.raw_min, -dy), one * 4))
        x_top = int(rng.integers(cfg.screen.raw_min, cfg.screen.raw_max + 1))
        e = edge_start(cfg, x_top, y_top, dx, dy)
        first = max(pixel_row(cfg, y_top), 0)
        if first >= min(pixel_row(cfg, y_top + dy), cfg.height):
            assert e == Edge()
            continue
        assert (e.x, e.err) == exact_edge(cfg, x_top, y_top, dx, dy, first), (x_top, y_top, dx, dy)
        many = pixel_row(cfg, y_top + dy) - pixel_row(cfg, y_top) >= 2
        assert (e.step, e.inc, e.den) == ((dx // dy, dx % dy) if many else (0, 0)) + (dy,)


def test_divider_corrections_suffice():
    """Both divisions of an edge are made exact by one correction step: the
    divider's rounded quotient is within one of the floor for every divisor
    dy and the largest dividends (the error grows with the dividend), and
    for random ones. A quotient off by more would raise in the model."""
    cfg = RasterConfig()
    dy = np.arange(1, 4096)
    for dx in (4095, -4095, 4094, -4094, 2047, -2049, 1, -1):
        assert np.all(np.abs(approx_quotient(cfg, np.full(dy.shape, dx), dy) - dx / dy) < 1), dx
    # m = k dx + floor((dx - dy - 1) / 2), k < dy: at its largest and at random
    for m in ((dy - 1) * 4095 + ((4095 - dy - 1) >> 1), -(dy - 1) * 4095 + ((-4095 - dy - 1) >> 1),
              (dy - 1) * 4095 // 2 + 7, dy // 3):
        assert np.all(np.abs(approx_quotient(cfg, m, dy) - m / dy) < 1)
    rng = np.random.default_rng(4)
    d = rng.integers(1, 4096, 200_000)
    m = rng.integers(-d * 4096, d * 4096)
    assert np.all(np.abs(approx_quotient(cfg, m, d) - m / d) < 1)


@pytest.mark.parametrize("bits", [4, 8])
def test_divider_corrections_suffice_subpixel(bits):
    """With subpixel bits, the same for the quotients the set-up divides:
    dx / dy of an edge of more than one row (dy > P, so below 4096 in
    magnitude) at the largest |dx| for every dy, and m / dy at its largest
    for every dy."""
    cfg = RasterConfig(subpixel_bits=bits)
    one, span = cfg.subpixel_one, cfg.span
    dy = np.arange(one + 1, span + 1)
    for dx in (span, -span, span - 1, -span + 1, span // 2, 1, -1):
        assert np.all(np.abs(approx_quotient(cfg, np.full(dy.shape, dx), dy) - dx / dy) < 1), dx
    # the first visible row's centre on the edge: T < 2 dy doubled units
    dy = np.arange(1, span + 1)
    top = ((2 * dy - 1) * span + (one - 2) * dy - 1) // (2 * one)
    bottom = (-(2 * dy - 1) * span - one * dy - 1) // (2 * one)
    for m in (top, bottom, top // 2 + 7):
        assert np.abs(m).max() <= cfg.edge_dividend_max < 1 << cfg.divider.a_width
        assert np.all(np.abs(approx_quotient(cfg, m, dy) - m / dy) < 1)


def test_divider_corrections_exhaustive():
    """Every dx / dy of an edge, -4095..4095 over 1..4095 (33.5 million
    quotients, vectorized: a few seconds)."""
    cfg = RasterConfig()
    dx = np.arange(-4095, 4096)
    for dy in range(1, 4096):
        assert np.all(np.abs(approx_quotient(cfg, dx, np.full(dx.shape, dy)) - dx / dy) < 1), dy


@pytest.mark.parametrize("tables,bounds", [
    # the default: 64-entry tables (logic), reciprocal error about 2^-14.8
    ({}, {"depth": 1.0, "attr": 1.0, "rgb": 0.05, "normal": 0.5}),
    # 256-entry tables (block RAM, a slower clock), about 2^-16.7
    ({"table_size": 256, "log_frac": 20}, {"depth": 0.3, "attr": 0.3, "rgb": 0.05,
                                          "normal": 0.15}),
])
def test_accuracy_figures(tables, bounds):
    """Coverage exact; the interpolators' error, before rounding to an
    integer, within eps * (half the channel's range over the triangle) +
    2^-17 per pixel of distance from the plane's anchor, eps the
    reciprocal's relative error."""
    f = raster_accuracy(RasterConfig(width=1024, height=1024, **tables))
    assert f["coverage_mismatches"] == 0 and f["edge_err_px"] == 0
    assert f["pixels"] > 10_000_000
    assert f["far_end"]["span_length"] == 1024
    for kind, bound in bounds.items():
        assert f[kind]["max_err_lsb"] < bound, (kind, f[kind])
        assert f["far_end"]["err_lsb"][kind] < bound, (kind, f["far_end"])
        assert f[kind]["max_out_err_lsb"] <= 0.5 + f[kind]["max_err_lsb"]


# -- watertightness ----------------------------------------------------------

def coverage_counts(frags, size=64):
    counts = np.zeros((size, size), np.int64)
    np.add.at(counts, (frags[:, 1], frags[:, 0]), 1)
    return counts


def rtl_frags(run):
    return np.array([[o["x"], o["y"]] for o in run.outputs], np.int64).reshape(-1, 2)


@pytest.mark.parametrize("mesh", ["jittered", "regular"])
def test_watertight_grid(mesh):
    """A grid of triangles sharing edges, reaching past the viewport: every
    pixel covered exactly once, in the model and in the RTL."""
    tris = jittered_grid(21) if mesh == "jittered" else regular_grid()
    cfg = RasterConfig()
    frags, _ = rasterize(tris, cfg)
    assert np.all(coverage_counts(frags) == 1)
    run, _ = check_raster(tris, name=f"watertight_{mesh}", seed=22, buffers=False)
    assert np.all(coverage_counts(rtl_frags(run)) == 1)


@pytest.mark.parametrize("seed", [31, 32])
def test_watertight_fan(seed):
    """Triangles around one vertex: no pixel twice, every pixel whose centre
    is strictly inside the fan's outline once, and any other covered pixel's
    centre on the outline itself (where the fill rule decides)."""
    tris, poly = fan(seed)
    frags, _ = rasterize(tris, RasterConfig())
    py, px = np.mgrid[0:64, 0:64]
    inside = strictly_inside(poly, px, py)
    assert inside.sum() > 500
    run, _ = check_raster(tris, name=f"fan_{seed}", seed=seed, buffers=False)
    for counts in (coverage_counts(frags), coverage_counts(rtl_frags(run))):
        assert counts.max() == 1
        assert np.all(counts[inside] == 1)
        extra = (counts == 1) & ~inside
        assert np.all(on_outline(poly, px[extra], py[extra]))


# -- cycles ------------------------------------------------------------------

def idle_cycles(run):
    oc = run.out_cycles
    return (oc[-1] - oc[0] + 1) - len(oc)


def test_squares_full_rate():
    """One fragment per cycle from the first to the last: spans, rows and
    triangles follow each other with no idle cycle."""
    tris = squares(12)
    run, frags = check_raster(tris, name="squares_rate", gap=0, stall=0, buffers=False)
    assert len(frags) == 12 * 100
    assert idle_cycles(run) == 0
    assert run.out_cycles[0] - run.in_cycles[0] == Rasterizer.latency


def test_squares_light_rate():
    """The consumer takes a fragment every 2 cycles (the light unit): 200
    cycles per 10 x 10 square in steady state (target: at most 220)."""
    n = 12
    tris = squares(n)
    run, _ = check_raster(tris, name="squares_light", gap=0, ready_every=2, buffers=False,
                          max_cycles=5000)
    oc = run.out_cycles
    steady = (oc[-1] - oc[100]) / (n - 1)          # from the second square's first fragment
    assert steady == pytest.approx(200, abs=0.5)
    assert run.cycles / n <= 220


def test_big_triangle_full_rate():
    tris = [tri((0, 0), (64, 0), (3, 63)), tri((63, 2), (61, 64), (0, 40))]
    run, frags = check_raster(tris, name="big_rate", gap=0, stall=0, buffers=False)
    assert len(frags) > 3000
    assert idle_cycles(run) == 0


def test_setup_interval_on_tiny_triangles():
    """Single-pixel triangles: the set-up's interval (8 cycles) is the
    limit, a fragment every 8 cycles, never fewer."""
    tris = [tri((x, y), (x + 2, y), (x, y + 2)) for y in range(2, 60, 8) for x in range(2, 60, 8)]
    run, frags = check_raster(tris, name="tiny_rate", gap=0, stall=0, buffers=False)
    assert len(frags) == len(tris)
    gaps = np.diff(run.out_cycles)
    assert set(gaps.tolist()) == {Rasterizer.initiation_interval}


def test_stalls_hold_output():
    """Heavy stalls (ready low 80% of the time): the harness checks that a
    stalled fragment holds; nothing lost, duplicated or reordered."""
    tris = random_triangles(30, 41, "small") + squares(2)
    check_raster(tris, name="raster_stall", gap=0.1, stall=0.8, seed=42, buffers=False)


#: The enable registers loaded a cycle ahead (hdl.pipeline.load_ahead):
#: the walker's data enables and ``mul_free``, the set-up's lane and
#: triangle enables.
ENABLE_REGISTERS = {"tri_adv", "lane_adv", "mul_free", "en_emit", "en_pix_take", "en_m2_free",
                    "en_clip_free", "en_row_go", "en_fill"}


def test_enable_registers_are_asserted():
    """Elaborated to check its invariants, the rasterizer asserts of each
    enable register that it equals the free it stands for; the formal flow
    proves it (tests/test_formal.py) and every simulated run checks it on
    every cycle (sim/engines/harness.py)."""
    text = rtlil.convert(Rasterizer(width=8, height=8), platform=CheckInvariants())
    asserted = set(re.findall(r"(\w+) differs from the free it is loaded ahead with", text))
    assert asserted == ENABLE_REGISTERS
    assert "differs from the free" not in rtlil.convert(Rasterizer(width=8, height=8))


def test_enable_registers_hold_their_frees():
    """A run with random gaps and stalls, each enable register checked
    against its free on every cycle."""
    tris = random_triangles(40, 7, "small") + squares(2) + random_triangles(10, 8, "thin")
    frags, _ = rasterize(tris, RasterConfig())
    cosim(Rasterizer(), tris, fragment_payloads(frags), name="enables", seed=5, gap=0.3,
          stall=0.4, n_outputs=len(frags), extra_cycles=30)


def test_a_wrong_enable_is_caught():
    """An enable register loaded with the wrong next value fails the
    simulated run at its first wrong cycle."""
    m = Module()
    count, en = Signal(3, name="count"), Signal(name="en_wrong")
    m.d.sync += count.eq(count + 1)
    load_ahead(m, en, count == 3, count == 3, platform=CheckInvariants())   # ahead is late
    sim = Simulator(m)
    sim.add_clock(1e-8)

    async def bench(ctx):
        for _ in range(8):
            await ctx.tick()
    sim.add_testbench(bench)
    with pytest.raises(AssertionError, match="en_wrong differs from the free"):
        sim.run()


def test_busy_falls():
    """``busy`` is high while a triangle is in flight and falls after its
    last fragment, also for a triangle with no record."""
    dut = Rasterizer()
    seen = []

    async def finish(ctx):
        for _ in range(10):
            seen.append(ctx.get(dut.busy))
            await ctx.tick()
    # empty triangles dropped while records leave, some in the same cycle
    rng = np.random.default_rng(3)
    shapes = [tri((3, 3), (9, 4), (5, 9)), tri((0, 0), (10, 10), (20, 20)), tri((1, 1), (2, 1), (1, 2))]
    tris = [shapes[k] for k in rng.integers(0, 3, 80)]
    run_stream(dut, tris, n_outputs=len(rasterize(tris, RasterConfig())[0]), finish=finish,
               gap=0.3, stall=0.3, seed=4)
    assert seen and not any(seen)


# -- configuration, Verilog ---------------------------------------------------

def test_config_errors():
    with pytest.raises(ValueError, match="width must be from 1 to 2048, not 2049"):
        RasterConfig(width=2049)
    with pytest.raises(ValueError, match="attr_frac must be from 8 to 16, not 17"):
        RasterConfig(attr_frac=17)
    with pytest.raises(TypeError, match="tag_width must be an integer"):
        RasterConfig(tag_width="8")
    with pytest.raises(ValueError, match="table_size must be a power of two"):
        RasterConfig(table_size=100)


def test_generate_with_params_and_lint(tmp_path):
    out = tmp_path / "raster_1024.v"
    assert main(["generate", "--unit", "raster", "-o", str(out), "--param", "width=1024",
                 "--param", "height=768", "--param", "tag_width=3"]) == 0
    ok, messages = lint(out, top="raster_1024")
    assert ok, messages
    out = tmp_path / "depth_odd.v"
    assert main(["generate", "--unit", "depth", "-o", str(out), "--param", "width=40",
                 "--param", "height=24", "--param", "clear_rgb=0x102030"]) == 0
    ok, messages = lint(out, top="depth_odd")
    assert ok, messages
