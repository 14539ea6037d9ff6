"""The rasterizer's measured accuracy: the walker's model (:mod:`.walker`,
bit-exact with the RTL) against the exact references (:mod:`.raster_exact`),
over random triangles (:func:`raster_accuracy`) and over the stated set of
``docs/raster.md`` (:func:`raster_error_figures`, ``hshade accuracy
--raster``)."""

import functools
import itertools

import numpy as np

from ..formats import RasterConfig, RASTER_CHANNELS, SCREEN
from .divider import divide
from .raster_exact import interpolate_exact, spans_exact
from .setup import setup
from .walker import _channel_out, raw_values, spans


__all__ = ["ACCURACY_KINDS", "far_end_triangle", "raster_accuracy", "EXTREME_PATTERNS",
           "STEEP_EXAMPLE", "reciprocal_error", "AREA2_MAX", "reciprocal_error_range",
           "ACCURACY_COUNT", "accuracy_set", "triangle_error", "error_bound",
           "ACCURACY_VIEWPORTS", "viewport_errors", "raster_error_figures"]


#: The channel kinds of :func:`raster_accuracy`: channel index and the range
#: its vertex values are drawn from.
ACCURACY_KINDS = {
    "depth": (0, 0, (1 << 16) - 1),           # SCREEN_DEPTH, the full range
    "attr": (1, -(1 << 15), (1 << 15) - 1),   # ATTR, the full range (worst case)
    "rgb": (2, 0, 255),                       # a Gouraud intensity
    "normal": (3, -(1 << 14), 1 << 14),       # a NORMAL component
}


def _make_triangle(xy, vals, tag=0):
    """A triangle dict from three (x, y) and three rows of channel values
    (depth, then the attributes)."""
    return {"v": [{"x": int(x), "y": int(y), "z": int(v[0]), "attr": [int(a) for a in v[1:]]}
                  for (x, y), v in zip(xy, vals)],
            "tag": tag & 0xFF}


def _accuracy_triangles(cfg, count, seed):
    """Random triangles: a quarter anywhere in the coordinate range, a
    quarter within the viewport, a quarter thin (two vertices within 2
    pixels), a quarter large and partly off-screen; channel values drawn
    over each kind's full range."""
    rng = np.random.default_rng(seed)
    w, h = cfg.width, cfg.height
    tris = []
    for t in range(count):
        kind = t % 4
        if kind == 0:
            xy = rng.integers(-2048, 2048, (3, 2))
        elif kind == 1:
            xy = np.stack([rng.integers(0, w + 1, 3), rng.integers(0, h + 1, 3)], 1)
        elif kind == 2:
            a = np.array([rng.integers(-w // 2, w + w // 2), rng.integers(-h // 2, h + h // 2)])
            b = np.array([rng.integers(-w // 2, w + w // 2), rng.integers(-h // 2, h + h // 2)])
            xy = np.stack([a, b, a + rng.integers(-2, 3, 2)])
        else:
            xy = np.stack([rng.integers(-w, 2 * w, 3), rng.integers(-h, 2 * h, 3)], 1)
        vals = np.zeros((3, RASTER_CHANNELS), np.int64)
        for c, lo, hi in ACCURACY_KINDS.values():
            vals[:, c] = rng.integers(lo, hi + 1, 3)
        tris.append(_make_triangle(xy, vals, t))
    return tris


def far_end_triangle(cfg=RasterConfig(), rise=0):
    """A triangle whose first row is a span of the viewport's full width,
    every channel going from the bottom to the top of its range along that
    span (the first vertex at its start); its third vertex ``rise`` rows
    above the viewport's last row, below the middle of the span (so that
    both edges are steep enough for the full row), which changes the area
    and so the reciprocal's error."""
    w, h = cfg.width, cfg.height
    y2 = h - 1 - rise
    if not w // 2 < y2 < h:
        raise ValueError(f"far_end_triangle: no full-width row for rise {rise} in {w} x {h}")
    lows = [lo for _, lo, _ in ACCURACY_KINDS.values()]
    highs = [hi for _, _, hi in ACCURACY_KINDS.values()]
    mids = [(lo + hi) // 2 for lo, hi in zip(lows, highs)]
    return {"v": [{"x": 0, "y": 0, "z": lows[0], "attr": lows[1:]},
                  {"x": w, "y": 0, "z": highs[0], "attr": highs[1:]},
                  {"x": w // 2, "y": y2, "z": mids[0], "attr": mids[1:]}], "tag": 0}


def _covered_rows(tri, cfg):
    """The set-up record of ``tri`` (or None), its rows ``{y: (xs, xe)}`` as
    the walker covers them, and the pixels where that coverage differs from
    the exact edge functions (:func:`spans_exact`)."""
    rec = setup(tri, cfg)
    got = {} if rec is None else {y: (xs, xe) for y, xs, xe in spans(rec, cfg)}
    want = spans_exact(tri, cfg)
    mismatches = 0
    for y in set(got) | set(want):
        (a, b), (c, d) = got.get(y, (0, 0)), want.get(y, (0, 0))
        overlap = max(0, min(b, d) - max(a, c))
        mismatches += (b - a) + (d - c) - 2 * overlap
    return rec, got, mismatches


def raster_accuracy(cfg=None, count=200, seed=0, samples_per_span=4):
    """The rasterizer's model against exact coverage and float64
    interpolation over random triangles; the RTL is bit-exact with this
    model. (:func:`raster_error_figures` measures the stated set of
    ``docs/raster.md``, which adds the triangles at the coordinate limits,
    with extreme slopes and with the reciprocal's worst areas.)

    Returns a dict:

    * ``coverage_mismatches``: pixels where the walker's coverage differs
      from the exact edge functions with the top-left rule
      (:func:`spans_exact`), over ``count`` random triangles: 0, the edges
      are exact (``edge_err_px`` is then 0 too);
    * for each channel kind of :data:`ACCURACY_KINDS` (depth, a full-range
      attribute, an RGB intensity, a NORMAL component): ``max_err_lsb``,
      the largest |interpolated - exact| before rounding, in LSBs of the
      integer output, exact over every covered pixel (the error is affine
      along a span, so it peaks at a span's end, and both ends are
      measured); ``max_out_err_lsb``, the same for the rounded, clamped
      output, and ``mean_err_lsb``, over both ends and
      ``samples_per_span`` random pixels of each span;
    * ``far_end``: the largest unrounded error, per kind, at the last pixel
      of a span of the viewport's full width along which every channel
      sweeps its whole range (:func:`far_end_triangle`, 32 of them with
      different areas; the viewport must be at least about half as high as
      wide);
    * ``triangles``, ``pixels``, ``viewport``, ``attr_frac``.

    The default viewport is the largest, 1024 x 1024.
    """
    cfg = RasterConfig(width=1024, height=1024) if cfg is None else cfg
    rng = np.random.default_rng(seed + 1)
    one = 1 << cfg.attr_frac
    mismatches, pixels = 0, 0
    raw_err = {k: [] for k in ACCURACY_KINDS}
    out_err = {k: [] for k in ACCURACY_KINDS}
    for tri in _accuracy_triangles(cfg, count, seed):
        rec, got, missed = _covered_rows(tri, cfg)
        mismatches += missed
        if not got:
            continue
        ys = np.array(list(got), np.int64)
        bounds = np.array([got[y] for y in ys.tolist()], np.int64)
        pixels += int((bounds[:, 1] - bounds[:, 0]).sum())
        picks = [bounds[:, 0], bounds[:, 1] - 1]
        for _ in range(samples_per_span):
            picks.append(rng.integers(bounds[:, 0], bounds[:, 1]))
        x = np.concatenate(picks)
        y = np.tile(ys, len(picks))
        raw = raw_values(rec, x, y, cfg)
        exact = interpolate_exact(tri, x, y)
        for kind, (c, _, _) in ACCURACY_KINDS.items():
            raw_err[kind].append(np.abs(raw[:, c] / one - exact[:, c]))
            out = _channel_out(raw[:, c], rec.channels[c], cfg)
            out_err[kind].append(np.abs(out - exact[:, c]))
    figures = {"coverage_mismatches": int(mismatches), "edge_err_px": 0 if mismatches == 0 else None,
               "triangles": count, "pixels": pixels, "viewport": [cfg.width, cfg.height],
               "attr_frac": cfg.attr_frac}
    for kind in ACCURACY_KINDS:
        e, o = np.concatenate(raw_err[kind]), np.concatenate(out_err[kind])
        figures[kind] = {"max_err_lsb": float(e.max()), "mean_err_lsb": float(e.mean()),
                         "max_out_err_lsb": float(o.max()), "samples": int(e.size)}
    worst = {kind: 0.0 for kind in ACCURACY_KINDS}
    rises = range(min(32, cfg.height - 1 - cfg.width // 2))
    length = cfg.width
    for rise in rises:
        tri = far_end_triangle(cfg, rise)
        rec = setup(tri, cfg)
        y, xs, xe = next(spans(rec, cfg))          # the first row: the full width
        length = min(length, xe - xs)
        x, y = np.array([xe - 1]), np.array([y])
        raw = raw_values(rec, x, y, cfg)[0] / one
        exact = interpolate_exact(tri, x, y)[0]
        for kind, (c, _, _) in ACCURACY_KINDS.items():
            worst[kind] = max(worst[kind], float(abs(raw[c] - exact[c])))
    figures["far_end"] = {"span_length": int(length), "triangles": len(rises),
                          "err_lsb": worst}
    return figures


# -- accuracy over the stated set -------------------------------------------
#
# The interpolation error at a covered pixel p, in LSBs of the output, is
#
#     eps (a(p) - am) + 2^-attr_frac (rx (px - xm) + ry (py - ym) - t)
#
# with eps the reciprocal's relative error (a common factor of both
# gradients), (xm, ym) the plane equation's anchor, the midpoint of the
# edge between the channel's smallest and largest vertices, and am the
# mean of their values, |rx|, |ry| <= 1/2 the gradients' rounding and t in
# {0, 1/2} the start's halving: so at most |eps| times half the channel's
# range over the triangle plus 2^-(attr_frac + 1) per pixel of distance
# from the anchor. The set below aims at both terms: the reciprocal's
# worst areas with the channel at opposite ends of its range on one vertex
# and on the other two (the first term at its largest, near any vertex),
# and vertices at the coordinate limits (the second).

#: The six ways of putting a triangle's three vertices at the low (0) and
#: high (1) ends of a range, not all at the same one.
EXTREME_PATTERNS = ((0, 0, 1), (0, 1, 0), (0, 1, 1), (1, 0, 0), (1, 0, 1), (1, 1, 0))


def _extreme_values(pattern):
    """Channel values of three vertices, every kind of
    :data:`ACCURACY_KINDS` at the end of its range that ``pattern`` names."""
    vals = np.zeros((3, RASTER_CHANNELS), np.int64)
    for c, lo, hi in ACCURACY_KINDS.values():
        vals[:, c] = [hi if p else lo for p in pattern]
    return vals


#: Depth 0 and 65535 on vertices a few pixels apart, on the 64 x 64
#: viewport (the attributes follow the same pattern): a small triangle with
#: an extreme slope, on which the reciprocal's error is multiplied by
#: nearly the whole depth range.
STEEP_EXAMPLE = _make_triangle([(34, 31), (52, 28), (41, 37)], _extreme_values((1, 0, 1)))


def _limit_triangles(cfg):
    """Every triple of twelve points: the corners of the coordinate range,
    the points of its sides on the viewport's middle lines, and the
    viewport's corners (so scissored on every side); the channels at the
    ends of their ranges, the patterns in turn."""
    lo, hi = SCREEN.raw_min, SCREEN.raw_max
    w, h = cfg.width, cfg.height
    points = [(lo, lo), (hi, lo), (lo, hi), (hi, hi), (lo, h // 2), (hi, h // 2),
              (w // 2, lo), (w // 2, hi), (0, 0), (w, 0), (0, h), (w, h)]
    return [_make_triangle(xy, _extreme_values(EXTREME_PATTERNS[k % len(EXTREME_PATTERNS)]), k)
            for k, xy in enumerate(itertools.combinations(points, 3))]


def _steep_triangles(cfg, count, seed):
    """Small triangles with extreme slopes, the channels at the ends of
    their ranges in a random pattern: in turn, tiny ones (the other two
    vertices within 1 to 16 pixels of the first, which lies in the
    viewport) and slivers (two vertices far apart, the third within 2
    pixels of the line between them)."""
    rng = np.random.default_rng(seed + 2)
    w, h = cfg.width, cfg.height
    reaches = (1, 2, 3, 4, 6, 8, 12, 16)
    tris = []
    for t in range(count):
        if t % 2 == 0:
            reach = reaches[(t // 2) % len(reaches)]
            a = np.array([rng.integers(0, w), rng.integers(0, h)])
            xy = np.stack([a, a + rng.integers(-reach, reach + 1, 2),
                           a + rng.integers(-reach, reach + 1, 2)])
        else:
            a = np.array([rng.integers(-w // 2, w + w // 2), rng.integers(-h // 2, h + h // 2)])
            b = np.array([rng.integers(-w // 2, w + w // 2), rng.integers(-h // 2, h + h // 2)])
            c = np.rint(a + rng.random() * (b - a)).astype(np.int64) + rng.integers(-2, 3, 2)
            xy = np.stack([a, b, c])
        xy = np.clip(xy, SCREEN.raw_min, SCREEN.raw_max)
        pattern = EXTREME_PATTERNS[rng.integers(len(EXTREME_PATTERNS))]
        tris.append(_make_triangle(xy, _extreme_values(pattern), t))
    return tris


def _transposed(tri):
    """``tri`` with x and y swapped."""
    return {"v": [dict(v, x=v["y"], y=v["x"]) for v in tri["v"]], "tag": tri["tag"]}


def _sweep_triangles(cfg):
    """Full-range sweeps: every :func:`far_end_triangle` of the viewport
    (a full-width first row along which each channel goes from one end of
    its range to the other, up to 32 areas), and the same transposed (a
    full-height first column)."""
    w, h = cfg.width, cfg.height
    tris = [far_end_triangle(cfg, rise) for rise in range(min(32, h - 1 - w // 2))]
    across = RasterConfig(width=h, height=w)
    tris += [_transposed(far_end_triangle(across, rise))
             for rise in range(min(32, w - 1 - h // 2))]
    return tris


@functools.lru_cache(maxsize=8)
def _reciprocal_table(divider, dividend):
    """The divider's raw ``dividend`` / area_n (14 fractional bits, the
    dividend about 2^23) for every normalized area, 2^19 to 2^20 - 1, in
    order: R before the halving of a quotient of 2^18 or more."""
    top = RasterConfig.AREA_NORM_BITS - 1
    area_n = np.arange(1 << top, 1 << (top + 1), dtype=np.int64)
    raw, _ = divide(np.full(area_n.shape, dividend), area_n, divider)
    return raw


def _normalized(mag, cfg):
    """|area2| normalized as :func:`~hshade.model.setup.reciprocal` does:
    ``(area_n, sA)``, vectorized."""
    msb = np.frexp(mag.astype(np.float64))[1] - 1          # exact below 2^53
    shift = msb - (cfg.AREA_NORM_BITS - 1)
    return np.where(shift >= 0, mag >> np.maximum(shift, 0), mag << np.maximum(-shift, 0)), shift


def reciprocal_error(area2, cfg=RasterConfig()):
    """The relative error of the set-up's reciprocal of each ``area2``
    (an int array): R 2^-(37 + sA) |area2| - 1, R and sA as
    :func:`~hshade.model.setup.reciprocal` computes them (vectorized)."""
    mag = np.abs(np.asarray(area2, np.int64))
    area_n, shift = _normalized(mag, cfg)
    table = _reciprocal_table(cfg.divider, cfg.recip_dividend)
    raw = table[area_n - (1 << (cfg.AREA_NORM_BITS - 1))]
    # R = raw, or floor(raw / 2) with sA - 1 when raw has 19 bits
    over = raw >> cfg.RECIP_WIDTH
    held = (raw >> over) << over
    scale = 2.0 ** -(cfg.RECIP_SCALE + cfg.RECIP_QUOT_FRAC)
    return held * (mag * 2.0 ** -shift) * scale - 1


#: The largest |area2| of a triangle in the coordinate range: the square of
#: its span (a triangle covers at most half of a square around it).
AREA2_MAX = (SCREEN.raw_max - SCREEN.raw_min) ** 2


def _extreme_areas(cfg, lo, hi):
    """The areas in lo..hi (|area2|, lo >= 1) with the reciprocal's largest
    and smallest error: ``(area_max, area_min)``. An area below 2^20 is
    normalized exactly (a table entry); above, area_n = area2 >> sA and the
    remainder r of the shift only raises the error, so per area_n the
    largest r in range gives the largest error and the smallest the
    smallest."""
    top = cfg.AREA_NORM_BITS - 1
    best = {}                                  # sign -> (error, area)
    for shift in range(-top, AREA2_MAX.bit_length() - top):
        a, b = max(lo, 1 << (top + shift)), min(hi, (1 << (top + 1 + shift)) - 1)
        if a > b:
            continue
        if shift <= 0:
            cands = [np.arange(a, b + 1, dtype=np.int64)] * 2
        else:
            n = np.arange(a >> shift, (b >> shift) + 1, dtype=np.int64) << shift
            cands = [np.minimum(n + (1 << shift) - 1, b), np.maximum(n, a)]
        for sign, area in zip((1, -1), cands):
            eps = sign * reciprocal_error(area, cfg)
            k = int(np.argmax(eps))
            if sign not in best or eps[k] > best[sign][0]:
                best[sign] = (float(eps[k]), int(area[k]))
    return best[1][1], best[-1][1]


def reciprocal_error_range(cfg=RasterConfig()):
    """The smallest and largest :func:`reciprocal_error` over every |area2|
    from 1 to :data:`AREA2_MAX` (every triangle of the coordinate range),
    exhaustive."""
    area_max, area_min = _extreme_areas(cfg, 1, AREA2_MAX)
    return (float(reciprocal_error(np.array([area_min]), cfg)[0]),
            float(reciprocal_error(np.array([area_max]), cfg)[0]))


def _reciprocal_triangles(cfg):
    """Triangles of every scale whose area gives the reciprocal its
    largest error of either sign: for heights d = 2, 3, 4, 6, ... 1599, the
    triangle (X, Y), (X + a, Y + 1), (X + c, Y + d), 2 area = a d - c
    (0 <= c < d, d / 2 <= a <= min(2 d, 2047); every area of that range
    has such an (a, c)); its bottom vertex in the viewport's columns, as near their
    middle as the coordinate range allows, and the triangle in the middle
    of its rows (at the bottom, when taller). Every channel at one end of
    its range on the top vertex and at the other on the other two, both
    ways; and each mirrored about its bottom vertex, where that fits."""
    w, h = cfg.width, cfg.height
    lo, hi = SCREEN.raw_min, SCREEN.raw_max
    tris = []
    d = 2
    while d <= hi + 1:
        a_lo, a_hi = max(1, d // 2), min(2 * d, hi)
        y0 = (h - d) // 2 if d <= h else h - d
        for area in _extreme_areas(cfg, a_lo * d - d + 1, a_hi * d):
            a = -(-area // d)
            c = a * d - area
            x0 = min(max(w // 2 - c, lo), hi - a, w - c)
            xy = np.array([(x0, y0), (x0 + a, y0 + 1), (x0 + c, y0 + d)])
            mirror = xy * [-1, 1] + [2 * (x0 + c), 0]
            shapes = [xy] + ([mirror] if lo <= mirror[:, 0].min() and mirror[:, 0].max() <= hi
                             else [])
            for pattern in ((0, 1, 1), (1, 0, 0)):
                tris += [_make_triangle(t, _extreme_values(pattern), d) for t in shapes]
        d = max(d + 1, d * 3 // 2)
    return tris


#: The random and the steep triangles of :func:`accuracy_set` by default,
#: each.
ACCURACY_COUNT = 400


def accuracy_set(cfg=RasterConfig(), count=ACCURACY_COUNT, seed=0):
    """The stated set of triangles for one viewport: ``[(label, triangle),
    ...]``, labels ``"<group> <index>"``. Groups: ``example``
    (:data:`STEEP_EXAMPLE`), ``random`` (``count`` of
    ``_accuracy_triangles``), ``limits`` (:func:`_limit_triangles`),
    ``steep`` (``count`` tiny triangles and slivers), ``sweep`` (the
    full-range sweeps) and ``reciprocal`` (the reciprocal's worst areas).
    A smaller ``count`` gives a subset of a larger one's set."""
    groups = {
        "example": [STEEP_EXAMPLE],
        "random": _accuracy_triangles(cfg, count, seed),
        "limits": _limit_triangles(cfg),
        "steep": _steep_triangles(cfg, count, seed),
        "sweep": _sweep_triangles(cfg),
        "reciprocal": _reciprocal_triangles(cfg),
    }
    return [(f"{name} {k}", tri) for name, tris in groups.items() for k, tri in enumerate(tris)]


def triangle_error(tri, cfg=RasterConfig(), samples_per_span=0, rng=None):
    """The walker's errors on one triangle against exact coverage and
    float64 interpolation: ``{"mismatches", "pixels", "kinds"}``, with
    ``kinds`` empty when it covers no pixel, else for each kind of
    :data:`ACCURACY_KINDS` ``err`` (the largest |interpolated - exact|
    before rounding, in output LSBs, exact over every covered pixel: the
    error is affine along a span, so it peaks at an end of one), ``pixel``
    (where) and ``out_err`` (the same after rounding and clamping, over the
    spans' ends and ``samples_per_span`` random pixels of each)."""
    rec, got, mismatches = _covered_rows(tri, cfg)
    result = {"mismatches": int(mismatches), "pixels": 0, "kinds": {}}
    if not got:
        return result
    ys = np.array(list(got), np.int64)
    bounds = np.array([got[y] for y in ys.tolist()], np.int64)
    result["pixels"] = int((bounds[:, 1] - bounds[:, 0]).sum())
    picks = [bounds[:, 0], bounds[:, 1] - 1]
    rng = np.random.default_rng(0) if rng is None else rng
    picks += [rng.integers(bounds[:, 0], bounds[:, 1]) for _ in range(samples_per_span)]
    x, y = np.concatenate(picks), np.tile(ys, len(picks))
    ends = 2 * len(ys)
    raw = raw_values(rec, x, y, cfg)
    exact = interpolate_exact(tri, x, y)
    for kind, (c, _, _) in ACCURACY_KINDS.items():
        err = np.abs(raw[:ends, c] / (1 << cfg.attr_frac) - exact[:ends, c])
        k = int(np.argmax(err))
        out = _channel_out(raw[:, c], rec.channels[c], cfg)
        result["kinds"][kind] = {"err": float(err[k]), "pixel": [int(x[k]), int(y[k])],
                                 "out_err": float(np.abs(out - exact[:, c]).max())}
    return result


def error_bound(cfg=RasterConfig(), eps=None):
    """An upper bound of the error before rounding, per kind, for every
    triangle of the coordinate range on viewport ``cfg``: the largest |eps|
    (:func:`reciprocal_error_range`, unless given) times half the kind's
    range (the plane's anchor is the mean of the triangle's extreme values),
    plus 2^-(attr_frac + 1) (dx + dy + 1), dx and dy the largest distances
    from a point of the coordinate range (the anchor) to a pixel centre."""
    eps = max(abs(e) for e in reciprocal_error_range(cfg)) if eps is None else eps
    # the far pixel centre, w - 1/2, from a vertex at the coordinate minimum
    dist = (cfg.width - 0.5 - SCREEN.raw_min) + (cfg.height - 0.5 - SCREEN.raw_min)
    rounding = (dist + 1) / (1 << (cfg.attr_frac + 1))
    return {kind: eps * (hi - lo) / 2 + rounding for kind, (_, lo, hi) in ACCURACY_KINDS.items()}


#: The viewports of :func:`raster_error_figures`: the smallest default, a
#: non-square one and the largest.
ACCURACY_VIEWPORTS = ((64, 64), (320, 240), (1024, 1024))


def viewport_errors(cfg=RasterConfig(), count=ACCURACY_COUNT, seed=0, samples_per_span=2):
    """The largest errors over :func:`accuracy_set` on viewport ``cfg``:
    per kind ``max_err_lsb`` (before rounding, exact over every covered
    pixel), ``max_out_err_lsb`` (after rounding, sampled; at most the
    former + 0.5, since rounding half up adds at most 0.5 and clamping to
    the vertices' range only brings a value nearer the exact one) and the
    triangle that gave it (``worst``: label, ``triangle``, ``pixel``);
    ``by_group`` (the largest error before rounding per group and kind),
    ``coverage_mismatches`` (0: the edges are exact), ``triangles``,
    ``groups`` (triangles per group), ``pixels``, ``viewport``."""
    rng = np.random.default_rng(seed + 3)
    tris = accuracy_set(cfg, count, seed)
    groups = {}
    for label, _ in tris:
        groups[label.split()[0]] = groups.get(label.split()[0], 0) + 1
    figures = {"viewport": [cfg.width, cfg.height], "triangles": len(tris), "groups": groups,
               "coverage_mismatches": 0, "pixels": 0,
               "kinds": {kind: {"max_err_lsb": 0.0, "max_out_err_lsb": 0.0, "worst": None}
                         for kind in ACCURACY_KINDS},
               "by_group": {g: dict.fromkeys(ACCURACY_KINDS, 0.0) for g in groups}}
    for label, tri in tris:
        res = triangle_error(tri, cfg, samples_per_span, rng)
        figures["coverage_mismatches"] += res["mismatches"]
        figures["pixels"] += res["pixels"]
        by_group = figures["by_group"][label.split()[0]]
        for kind, r in res["kinds"].items():
            by_group[kind] = max(by_group[kind], r["err"])
            fig = figures["kinds"][kind]
            fig["max_out_err_lsb"] = max(fig["max_out_err_lsb"], r["out_err"])
            if r["err"] > fig["max_err_lsb"]:
                fig["max_err_lsb"] = r["err"]
                fig["worst"] = {"label": label, "triangle": tri, "pixel": r["pixel"]}
    return figures


def raster_error_figures(count=ACCURACY_COUNT, seed=0, viewports=ACCURACY_VIEWPORTS, **params):
    """The figures of ``hshade accuracy --raster``: :func:`viewport_errors`
    for each of ``viewports`` (``RasterConfig`` ``params`` besides the
    viewport, e.g. ``table_size``), with the reciprocal's error range and
    :func:`error_bound` for each."""
    out = {"count": count, "seed": seed, "params": params, "viewports": []}
    for width, height in viewports:
        cfg = RasterConfig(width=width, height=height, **params)
        figures = viewport_errors(cfg, count, seed)
        figures["bound_lsb"] = error_bound(cfg)
        out["viewports"].append(figures)
    out["reciprocal_error"] = list(reciprocal_error_range(RasterConfig(**params)))
    return out
