"""Exact references of the rasterizer: the pixels the top-left rule gives
a triangle, from exact integer edge functions at the pixel centres (no DDA,
no division), and float64 plane interpolation at them. The walker's model
(:mod:`.walker`) is measured against them (:mod:`.raster_accuracy`)."""

import numpy as np

from ..formats import RasterConfig
from .setup import vertex_channels


__all__ = ["coverage_exact", "spans_exact", "interpolate_exact"]


def _doubled_vertices(tri):
    """The vertices of ``tri`` doubled (so that with P = 1 a centre, 2x + 1,
    is an integer too), clockwise on screen (y down: the interior has
    e > 0), and twice the signed area before the reorder."""
    v = [(2 * int(p["x"]), 2 * int(p["y"])) for p in (tri["v"][k] for k in range(3))]
    area = (v[1][0] - v[0][0]) * (v[2][1] - v[0][1]) - (v[2][0] - v[0][0]) * (v[1][1] - v[0][1])
    return (v if area > 0 else [v[0], v[2], v[1]]), area


def _owns_edge(ax, ay, bx, by):
    """The top-left rule: a centre exactly on edge a -> b (clockwise) is
    the triangle's when the edge goes up the screen (a left edge, the
    interior to its right) or is horizontal going right (a top edge, the
    interior below)."""
    return by < ay or (by == ay and bx > ax)


def _pixel_range(lo, hi, one, limit):
    """Pixels whose centres may lie in lo..hi (doubled vertex units), within
    0..limit - 1, as a half-open range."""
    return max(lo // (2 * one) - 1, 0), min(hi // (2 * one) + 2, limit)


def coverage_exact(tri, cfg=RasterConfig()):
    """The pixels the top-left rule gives triangle ``tri`` (positions in
    ``cfg.screen``), from exact edge functions at the pixel centres (no
    DDA, no division): ``(x, y)`` int arrays, row-major.

    A pixel centre strictly inside is covered; one exactly on an edge is
    covered when the edge is a left or a top edge (:func:`_owns_edge`);
    one on a vertex must pass both edges' rules.
    """
    v, area = _doubled_vertices(tri)
    none = np.zeros(0, np.int64), np.zeros(0, np.int64)
    if area == 0:
        return none
    one = cfg.subpixel_one
    xs, ys = [p[0] for p in v], [p[1] for p in v]
    x_lo, x_hi = _pixel_range(min(xs), max(xs), one, cfg.width)
    y_lo, y_hi = _pixel_range(min(ys), max(ys), one, cfg.height)
    if x_lo >= x_hi or y_lo >= y_hi:
        return none
    py, px = np.mgrid[y_lo:y_hi, x_lo:x_hi].astype(np.int64)
    cx, cy = (2 * px + 1) * one, (2 * py + 1) * one
    inside = np.ones(px.shape, bool)
    for i in range(3):
        (ax, ay), (bx, by) = v[i], v[(i + 1) % 3]
        e = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        inside &= (e > 0) | ((e == 0) & _owns_edge(ax, ay, bx, by))
    return px[inside], py[inside]


def _ceil_div(a, b):
    """ceil(a / b) of integers, b > 0."""
    return -((-a) // b)


def spans_exact(tri, cfg=RasterConfig()):
    """The same coverage as :func:`coverage_exact`, row by row, from the edge
    functions solved exactly for x (integer floor division, no DDA):
    ``{y: (xs, xe)}`` for the rows with a pixel. O(rows), for big triangles."""
    v, area = _doubled_vertices(tri)
    if area == 0:
        return {}
    one = cfg.subpixel_one
    ys = [p[1] for p in v]
    out = {}
    for y in range(*_pixel_range(min(ys), max(ys), one, cfg.height)):
        cy = (2 * y + 1) * one
        lo, hi = 0, cfg.width            # pixels lo..hi-1
        for i in range(3):
            (ax, ay), (bx, by) = v[i], v[(i + 1) % 3]
            # e(cx) = (bx - ax)(cy - ay) - (by - ay)(cx - ax) = c0 - (by - ay) cx
            c0 = (bx - ax) * (cy - ay) + (by - ay) * ax
            d = by - ay
            if d == 0:                   # horizontal: e is constant along the row
                if not (c0 > 0 or (c0 == 0 and _owns_edge(ax, ay, bx, by))):
                    hi = lo
            elif d < 0:                  # left edge: e >= 0 <=> cx >= -c0 / -d
                cx_min = _ceil_div(-c0, -d)
                lo = max(lo, _ceil_div(cx_min - one, 2 * one))
            else:                        # right edge: e > 0 <=> cx < c0 / d
                cx_max = _ceil_div(c0, d) - 1
                hi = min(hi, (cx_max - one) // (2 * one) + 1)
        if lo < hi:
            out[y] = (lo, hi)
    return out


def interpolate_exact(tri, x, y, cfg=RasterConfig()):
    """float64 plane interpolation of every channel at the centres of pixels
    ``x``, ``y`` (positions in ``cfg.screen``): an array (len(x),
    RASTER_CHANNELS), unrounded."""
    verts = [tri["v"][k] for k in range(3)]
    one = cfg.subpixel_one
    p = np.array([(float(v["x"]) / one, float(v["y"]) / one) for v in verts])
    vals = np.array([vertex_channels(v) for v in verts], dtype=np.float64)
    d1, d2 = p[1] - p[0], p[2] - p[0]
    area = d1[0] * d2[1] - d2[0] * d1[1]
    qx, qy = np.asarray(x, np.float64) + 0.5 - p[0, 0], np.asarray(y, np.float64) + 0.5 - p[0, 1]
    w1 = (qx * d2[1] - qy * d2[0]) / area
    w2 = (qy * d1[0] - qx * d1[1]) / area
    return vals[0] + w1[:, None] * (vals[1] - vals[0]) + w2[:, None] * (vals[2] - vals[0])
