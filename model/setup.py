"""Model of :mod:`hshade.hdl.raster.setup`: a triangle to its set-up record.

The record holds everything the span walker needs, as the same integers the
RTL's record holds:

* three edges, each walked from its top vertex down (the long edge v0-v2,
  and the short edges v0-v1 and v1-v2 of the vertices sorted by y), as the
  exact DDA state at the edge's first visible row;

Vertex positions are fixed point with ``cfg.subpixel_bits`` = S fractional
bits: a coordinate's unit is 1 / P pixel, P = 2^S, and the centre of pixel
(x, y) is at ((x + 1/2) P, (y + 1/2) P). Rows, columns, the edges' steps
and the gradients (per pixel) are in whole pixels.
* four channels (depth, then the three attributes), each as its value at
  column 0 of the first visible row and its gradients per pixel, modulo
  2^interp.width, with the clamp range of its vertices' values; each
  channel's plane is anchored at the midpoint of the edge between its
  smallest and its largest vertex (:func:`anchor_vertices`), so that the
  reciprocal's error, a common factor of both gradients, multiplies at
  most half the channel's range over the triangle;
* the rows: first visible, where the short side changes edge, past the last.

A triangle that covers no pixel for a reason the set-up sees at once (zero
area, or its bounding box off the viewport) has no record.
"""

from dataclasses import dataclass

import numpy as np

from ..formats import RasterConfig, RASTER_ATTRS, RASTER_CHANNELS
from .divider import divide


__all__ = ["Edge", "Channel", "SetupRecord", "sort_vertices", "pixel_row", "approx_quotient",
           "edge_start",
           "reciprocal", "anchor_vertices", "start_value",
           "setup", "record_payload", "triangle_payload", "vertex_channels"]


@dataclass(frozen=True)
class Edge:
    """An edge's DDA state at a row: ``x`` is the first pixel whose centre
    is on or right of the edge, ceil(x_edge((y + 1/2) P) / P - 1/2), and
    ``err`` the error term e = dy - 1 - (m mod dy), 0 <= e < dy, of the
    numerator m with x = floor(x_top / P) + floor(m / dy) + 1, which grows
    by dx a row (:func:`edge_start`). ``step`` = floor(dx / dy), ``inc`` =
    dx mod dy (both 0 for an edge of one row), ``den`` = dy. All zero for
    an edge with no visible row."""
    x: int = 0
    err: int = 0
    step: int = 0
    inc: int = 0
    den: int = 0

    def advance(self):
        """The state one row down."""
        err = self.err - self.inc
        if err < 0:
            return Edge(self.x + self.step + 1, err + self.den, self.step, self.inc, self.den)
        return Edge(self.x + self.step, err, self.step, self.inc, self.den)


@dataclass(frozen=True)
class Channel:
    """One interpolated channel: ``start`` is the value at pixel (0, y_start)
    and ``dx``, ``dy`` the gradients, raw ``interp`` numbers modulo
    2^interp.width (so unsigned here); ``lo``..``hi`` the clamp range."""
    start: int
    dx: int
    dy: int
    lo: int
    hi: int


@dataclass(frozen=True)
class SetupRecord:
    y_start: int
    y_switch: int
    y_end: int
    left_long: bool
    edges: tuple       # long v0-v2, short v0-v1, short v1-v2
    channels: tuple    # depth, attr[0], attr[1], attr[2]
    tag: int


def vertex_channels(vertex):
    """The channel values of a vertex dict: depth, then the attributes."""
    return (int(vertex["z"]),) + tuple(int(vertex["attr"][k]) for k in range(RASTER_ATTRS))


def sort_vertices(tri):
    """The vertices ordered by y, ties by input position (the RTL's ranks)."""
    verts = [tri["v"][k] for k in range(3)]
    order = sorted(range(3), key=lambda k: (int(verts[k]["y"]), k))
    return [verts[k] for k in order]


def pixel_row(cfg, y):
    """The first pixel row whose centre is at or below ``y`` (vertex
    units): ceil(y / P - 1/2). An edge from y_top to y_bottom has the rows
    ``pixel_row(y_top)`` to ``pixel_row(y_bottom) - 1``: a centre on a
    top vertex or a horizontal top edge is the triangle's, one on a bottom
    one is not (the top half of the top-left rule)."""
    return (2 * y + cfg.subpixel_one - 1) >> (cfg.subpixel_bits + 1)


def _exact_floor(cfg, quotient, a, b):
    """floor(a / b) and a mod b from an approximate integer ``quotient``:
    one multiply-subtract and a correction of one either way, as the RTL
    does. A divider too coarse for one step would be caught here."""
    rem = a - quotient * b
    if rem < 0:
        quotient, rem = quotient - 1, rem + b
    elif rem >= b:
        quotient, rem = quotient + 1, rem - b
    if not 0 <= rem < b:
        raise AssertionError(f"divider result {quotient} for {a} / {b} is more than one off")
    return quotient, rem


def approx_quotient(cfg, a, b):
    """a / b from the set-up's divider (|a| divided, the sign applied
    after), rounded to an integer; arrays or integers."""
    a = np.asarray(a, np.int64)
    raw, _ = divide(np.abs(a), b, cfg.divider)
    quot = (raw + (1 << (cfg.RECIP_QUOT_FRAC - 1))) >> cfg.RECIP_QUOT_FRAC
    quot = np.where(a < 0, -quot, quot)
    return int(quot) if quot.ndim == 0 else quot


def edge_start(cfg, x_top, y_top, dx, dy):
    """The exact DDA state of an edge (top vertex, dx, dy >= 0, vertex
    units) at its first visible row, max(pixel_row(y_top), 0).

    At a row whose centre is T (doubled vertex units) below the top vertex,
    the first pixel on or right of the edge is x = ceil(N / (2 P dy)), N =
    dy (2 x_top - P) + T dx. With x_top = P xi + xf (0 <= xf < P) and T =
    2 P k + T0 (k rows skipped above the viewport, T0 = (P - 2 y_top) mod
    2P the first row's), x = xi + floor(m / dy) + 1 with

        m = k dx + floor((T0 dx + (2 xf - P) dy - 1) / 2P),

    which grows by exactly dx a row: the DDA's numerator. Two divisions by
    dy, both through the log-space divider and both made exact by a
    one-step correction: dx / dy gives step and inc (0 / dy for an edge of
    one row, which is never stepped), m / dy the start x and, from its
    remainder s, the error term dy - 1 - s.
    """
    one, bits = cfg.subpixel_one, cfg.subpixel_bits
    row_top = pixel_row(cfg, y_top)
    y_first = max(row_top, 0)
    if dy == 0 or y_first >= min(pixel_row(cfg, y_top + dy), cfg.height):
        return Edge()
    k = y_first - row_top
    # an edge of one row is never stepped within its triangle; its step
    # would be as large as dx P, beyond the divider's one-step correction
    per_row = dx if pixel_row(cfg, y_top + dy) - row_top >= 2 else 0
    step, rem = _exact_floor(cfg, approx_quotient(cfg, per_row, dy), per_row, dy)
    first_row = (one - 2 * y_top) % (2 * one)
    frac = x_top & (one - 1)
    m = k * dx + ((first_row * dx + (2 * frac - one) * dy - 1) >> (bits + 1))
    jump, s = _exact_floor(cfg, approx_quotient(cfg, m, dy), m, dy)
    return Edge(x=(x_top >> bits) + jump + 1, err=dy - 1 - s, step=step, inc=rem, den=dy)


def reciprocal(cfg, area2):
    """``(R, sA)``: 1 / |area2| ~ R * 2^-(37 + sA), R < 2^18.

    |area2| is normalized to ``AREA_NORM_BITS`` bits with its leading one on
    top (area_n = |area2| * 2^-sA, truncated), and R = D / area_n from the
    divider with 14 fractional bits, D = ``cfg.recip_dividend``, 2^23 less
    an offset that centres the divider's relative error on zero (82 with
    the default precision; R is then 2^17 - 1 to 2^18 - 3). A quotient of
    2^18 or more, which R's width cannot hold, is halved, with sA - 1.
    """
    mag = abs(area2)
    top = cfg.AREA_NORM_BITS - 1
    msb = max(mag.bit_length() - 1, 0)
    shift = msb - top
    area_n = mag >> shift if shift >= 0 else mag << -shift
    raw, _ = divide(cfg.recip_dividend, area_n, cfg.divider)
    raw = int(raw)
    if raw >> (cfg.RECIP_WIDTH + 1):
        raise AssertionError(f"reciprocal {raw} of {area_n} out of range")
    if raw >> cfg.RECIP_WIDTH:
        return raw >> 1, shift - 1
    return raw, shift


def _round_shift(value, shift):
    return (value + (1 << (shift - 1))) >> shift


def anchor_vertices(values):
    """``(lo, hi)``: the indices of the vertices (sorted) with a channel's
    smallest and largest of three ``values``, never the same one, ties
    broken as the RTL's three comparisons a0 < a1, a0 < a2, a1 < a2 do."""
    a0, a1, a2 = values
    lo = 0 if a0 < a1 and a0 < a2 else 1 if a1 < a2 else 2
    hi = 0 if a0 >= a1 and a0 >= a2 else 1 if a1 >= a2 else 2
    return lo, hi


def start_value(cfg, values, points, y_start, grad_x, grad_y):
    """A channel's value at the centre of pixel (0, y_start), raw
    ``interp`` modulo 2^interp.width, from the plane through the midpoint
    (xm, ym) of the edge between its smallest and largest vertices
    (:func:`anchor_vertices`), where the value is their mean am:

        am + Gx (P/2 - xm) / P + Gy ((y_start + 1/2) P - ym) / P
          = (2 P am + Gx fx + Gy fy) / 2P,  fx = P - xl - xh,
                                            fy = (2 y_start + 1) P - yl - yh

    with 2 am = al + ah an integer: the sum modulo 2^(interp.width + 1 +
    S), floored by 2P. ``points`` are the sorted vertices' (x, y) in vertex
    units, the gradients (per pixel) modulo 2^(interp.width + 1 + S)."""
    lo, hi = anchor_vertices(values)
    (xl, yl), (xh, yh) = points[lo], points[hi]
    one, bits = cfg.subpixel_one, cfg.subpixel_bits
    twice = (((values[lo] + values[hi]) << (cfg.attr_frac + bits)) + (one - xl - xh) * grad_x
             + ((2 * y_start + 1) * one - yl - yh) * grad_y)
    return (twice & ((1 << (cfg.interp.width + 1 + bits)) - 1)) >> (bits + 1)


def setup(tri, cfg=RasterConfig(), origin=(0, 0)):
    """The :class:`SetupRecord` of triangle ``tri`` (a dict as the stream takes
    it: ``{"v": [{"x", "y", "z", "attr": [3]}] * 3, "tag"}``, positions in
    ``cfg.screen``) drawn into the ``cfg.width`` x ``cfg.height`` tile whose
    top-left pixel is ``origin`` (x, y) of the frame, or ``None`` when it
    has none there. The record is in the tile's coordinates
    (``cfg.tile_xy``): the vertices less the origin, the order of their
    rows unchanged."""
    v0, v1, v2 = sort_vertices(tri)
    one = cfg.subpixel_one
    ox, oy = origin[0] * one, origin[1] * one
    x0, x1, x2 = (int(v["x"]) - ox for v in (v0, v1, v2))
    y0, y1, y2 = (int(v["y"]) - oy for v in (v0, v1, v2))
    dx1, dy1, dx2, dy2 = x1 - x0, y1 - y0, x2 - x0, y2 - y0
    area2 = dx1 * dy2 - dx2 * dy1
    rows = [pixel_row(cfg, y) for y in (y0, y1, y2)]
    y_start, y_end = max(rows[0], 0), min(rows[2], cfg.height)
    if area2 == 0 or y_start >= y_end or off_columns(cfg, (x0, x1, x2)):
        return None
    edges = (edge_start(cfg, x0, y0, dx2, dy2),
             edge_start(cfg, x0, y0, dx1, dy1),
             edge_start(cfg, x1, y1, x2 - x1, y2 - y1))

    points = ((x0, y0), (x1, y1), (x2, y2))
    channels = _channels(cfg, [vertex_channels(v) for v in (v0, v1, v2)], points, area2,
                         y_start)
    return SetupRecord(y_start=y_start, y_switch=min(max(rows[1], 0), cfg.height), y_end=y_end,
                       left_long=area2 > 0, edges=edges, channels=channels,
                       tag=int(tri["tag"]))


def _channels(cfg, vertex_values, points, area2, y_start):
    """Each channel's :class:`Channel`, of the sorted vertices' channel
    values and ``points`` (x, y), twice the area ``area2`` (nonzero) and
    the first visible row."""
    recip, area_shift = reciprocal(cfg, area2)
    shift = cfg.grad_shift_base + area_shift
    width, bits = cfg.interp.width, cfg.subpixel_bits
    mask, mask1 = (1 << width) - 1, (1 << (width + 1 + bits)) - 1
    sign = 1 if area2 > 0 else -1
    (x0, y0), (x1, y1), (x2, y2) = points
    dx1, dy1, dx2, dy2 = x1 - x0, y1 - y0, x2 - x0, y2 - y0
    channels = []
    for values in zip(*vertex_values):
        a0, a1, a2 = values
        da1, da2 = a1 - a0, a2 - a0
        num_x = sign * (da1 * dy2 - da2 * dy1)
        num_y = sign * (da2 * dx1 - da1 * dx2)
        # the gradients per pixel (num / area2 per vertex unit, times P),
        # kept modulo 2^(width + 1 + S) for the start's division by 2P
        grad_x = _round_shift((num_x * recip) << bits, shift) & mask1
        grad_y = _round_shift((num_y * recip) << bits, shift) & mask1
        start = start_value(cfg, values, points, y_start, grad_x, grad_y)
        channels.append(Channel(start=start, dx=grad_x & mask, dy=grad_y & mask,
                                lo=min(values), hi=max(values)))
    assert len(channels) == RASTER_CHANNELS
    return tuple(channels)


def off_columns(cfg, xs):
    """The vertices' x (vertex units) all lie left of, or at, the centre
    of column 0, or all right of the last column's: no centre can be
    inside, nor on a left edge."""
    first, last = cfg.centre_columns
    return max(xs) <= first or min(xs) > last


def record_payload(rec):
    """A :class:`SetupRecord` in the form the stream harness returns."""
    return {
        "y_start": rec.y_start, "y_switch": rec.y_switch, "y_end": rec.y_end,
        "left_long": int(rec.left_long),
        "edge": [{"x": e.x, "err": e.err, "step": e.step, "inc": e.inc, "den": e.den}
                 for e in rec.edges],
        "chan": [{"start": c.start, "dx": c.dx, "dy": c.dy, "lo": c.lo, "hi": c.hi}
                 for c in rec.channels],
        "tag": rec.tag,
    }


def triangle_payload(vertices, attrs=None, tag=0):
    """A triangle dict from ``vertices`` [(x, y, z), ...] and ``attrs``
    [(a, b, c), ...] (zeros if omitted)."""
    attrs = attrs if attrs is not None else [(0, 0, 0)] * 3
    return {"v": [{"x": int(x), "y": int(y), "z": int(z), "attr": [int(a) for a in at]}
                  for (x, y, z), at in zip(vertices, attrs)],
            "tag": int(tag)}
