"""Vectorized twins of :mod:`.setup` and :mod:`.raster`: the set-up and the
walker of N triangles at once, the same integers.

Each block of the per-triangle model has a twin here, named after it with
``_many``, that takes arrays with one entry per triangle (or per edge, row
or pixel) in place of one triangle's integers. The per-triangle model stays
the reference: ``tests/test_fast_model.py`` compares the two block by block
and record by record.

The arithmetic is int64 throughout. For triangles of the input formats
(coordinates in ``cfg.screen``, S = ``cfg.subpixel_bits`` fractional bits,
depths and attributes in their formats, which :func:`triangle_arrays`
checks) no intermediate needs a Python integer: a gradient's numerator
times the reciprocal is below 2^(29 + S) * 2^18; the walker's ``(y -
y_start) dy`` and ``x dx`` are below 2^11 * 2^34. Twice a channel's start
value is (a_lo + a_hi) 2^(attr_frac + S) plus two factors below 2^(13 + S)
times gradients modulo 2^(interp.width + 1 + S): its products may pass
2^63 when S > 4, and int64 arrays wrap modulo 2^64, which the start, taken
modulo 2^(interp.width + 1 + S), does not see.

The divider, log2 and exp2 models (and so their tables) are the ones the
per-triangle set-up calls: they already take arrays, and
:func:`~.setup.approx_quotient` is used as it is.
"""

from dataclasses import dataclass

import numpy as np

from ..formats import ATTR, RASTER_ATTRS, RASTER_CHANNELS, SCREEN_DEPTH, RasterConfig
from .arith import leading_one
from .divider import divide
from .raster import FRAGMENT_FIELDS
from .setup import Channel, Edge, SetupRecord, approx_quotient, pixel_row


__all__ = ["EDGE_FIELDS", "CHANNEL_FIELDS", "TriangleArrays", "triangle_arrays", "SetupArrays",
           "sort_vertices_many", "exact_floor_many", "edge_start_many", "reciprocal_many",
           "anchor_vertices_many", "gradients_many", "start_value_many", "setup_many", "records",
           "advance_many", "SpanArrays", "spans_many", "raw_values_many", "walk_many",
           "rasterize_many", "keep_freed_memory"]

#: Columns of :attr:`SetupArrays.edges`, as :class:`~.setup.Edge`'s fields.
EDGE_FIELDS = ("x", "err", "step", "inc", "den")
#: Columns of :attr:`SetupArrays.channels`, as :class:`~.setup.Channel`'s.
CHANNEL_FIELDS = ("start", "dx", "dy", "lo", "hi")


@dataclass(frozen=True)
class TriangleArrays:
    """N triangles as arrays: ``xy`` (N, 3, 2) vertex positions, ``chan``
    (N, 3, RASTER_CHANNELS) the vertices' channels (depth, then the
    attributes, as :func:`~.setup.vertex_channels`), ``tag`` (N,)."""
    xy: np.ndarray
    chan: np.ndarray
    tag: np.ndarray

    def __len__(self):
        return len(self.tag)


def _check_range(name, values, lo, hi):
    bad = (values < lo) | (values > hi)
    if bad.any():
        t = int(np.argwhere(bad)[0][0])
        raise ValueError(f"triangle {t}: a {name} outside {lo}..{hi}: {values[t].tolist()}")


def triangle_arrays(triangles, cfg=RasterConfig()):
    """:class:`TriangleArrays` of triangle dicts (as :func:`~.setup.setup`
    takes them), or of a :class:`TriangleArrays` (as int64). Raises ``ValueError``
    for a value outside its format (positions in ``cfg.screen``), where
    int64 could no longer hold the set-up's intermediates."""
    if isinstance(triangles, TriangleArrays):
        tris = TriangleArrays(*(np.asarray(a, np.int64) for a in
                                (triangles.xy, triangles.chan, triangles.tag)))
    else:
        # the fields of :func:`~.setup.vertex_channels`, read in one pass
        rows = [[(v["x"], v["y"], v["z"], *v["attr"][:RASTER_ATTRS]) for v in t["v"][:3]]
                for t in triangles]
        flat = np.array(rows, np.int64).reshape(len(rows), 3, 2 + RASTER_CHANNELS)
        tris = TriangleArrays(xy=flat[:, :, :2], chan=flat[:, :, 2:],
                              tag=np.array([int(t["tag"]) for t in triangles], np.int64))
    _check_range("coordinate", tris.xy, cfg.screen.raw_min, cfg.screen.raw_max)
    _check_range("depth", tris.chan[:, :, 0], SCREEN_DEPTH.raw_min, SCREEN_DEPTH.raw_max)
    _check_range("attribute", tris.chan[:, :, 1:], ATTR.raw_min, ATTR.raw_max)
    return tris


@dataclass(frozen=True)
class SetupArrays:
    """The set-up records of N triangles as arrays, one entry per triangle:
    ``keep`` (N,) whether it has a record (the other entries of a triangle
    without one are meaningless), ``y_start``, ``y_switch``, ``y_end``,
    ``left_long``, ``tag`` (N,), ``edges`` (N, 3, 5) with columns
    :data:`EDGE_FIELDS` (long, short top, short bottom), ``channels``
    (N, RASTER_CHANNELS, 5) with columns :data:`CHANNEL_FIELDS`."""
    keep: np.ndarray
    y_start: np.ndarray
    y_switch: np.ndarray
    y_end: np.ndarray
    left_long: np.ndarray
    edges: np.ndarray
    channels: np.ndarray
    tag: np.ndarray

    def __len__(self):
        return len(self.keep)


def sort_vertices_many(tris):
    """Twin of :func:`~.setup.sort_vertices`: ``(xy, chan)`` with each
    triangle's vertices ordered by y, ties by input position (a stable
    sort)."""
    order = np.argsort(tris.xy[:, :, 1], axis=1, kind="stable")
    return (np.take_along_axis(tris.xy, order[:, :, None], axis=1),
            np.take_along_axis(tris.chan, order[:, :, None], axis=1))


def exact_floor_many(quotient, a, b):
    """Twin of ``setup._exact_floor``: floor(a / b) and a mod b from the
    approximate ``quotient``, corrected by one either way."""
    rem = a - quotient * b
    low, high = rem < 0, rem >= b
    quotient = quotient - low + high
    rem = rem + np.where(low, b, 0) - np.where(high, b, 0)
    bad = (rem < 0) | (rem >= b)
    if bad.any():
        k = tuple(np.argwhere(bad)[0])
        raise AssertionError(f"divider result {quotient[k]} for {a[k]} / {b[k]} is more than "
                             f"one off")
    return quotient, rem


def edge_start_many(cfg, x_top, y_top, dx, dy, valid=True):
    """Twin of :func:`~.setup.edge_start` over arrays of edges (any shape):
    an array (..., 5) with columns :data:`EDGE_FIELDS`, zeros for an edge
    with no visible row. Edges where ``valid`` is false are zeros too (the
    triangle has no record; their numbers are not divided)."""
    one, bits = cfg.subpixel_one, cfg.subpixel_bits
    row_top = pixel_row(cfg, y_top)
    y_first = np.maximum(row_top, 0)
    visible = ((dy != 0) & (y_first < np.minimum(pixel_row(cfg, y_top + dy), cfg.height))
               & valid)
    # an edge not divided gets 0 / 1, which the divider takes
    dx, dy = np.where(visible, dx, 0), np.where(visible, dy, 1)
    k = np.where(visible, y_first - row_top, 0)
    per_row = np.where(pixel_row(cfg, y_top + dy) - row_top >= 2, dx, 0)
    step, rem = exact_floor_many(approx_quotient(cfg, per_row, dy), per_row, dy)
    first_row = (one - 2 * y_top) & (2 * one - 1)
    frac = x_top & (one - 1)
    m = k * dx + ((first_row * dx + (2 * frac - one) * dy - 1) >> (bits + 1))
    jump, s = exact_floor_many(approx_quotient(cfg, m, dy), m, dy)
    out = np.stack(np.broadcast_arrays((x_top >> bits) + jump + 1, dy - 1 - s, step, rem, dy),
                   axis=-1)
    return np.where(visible[..., None], out, 0)


def reciprocal_many(cfg, area2):
    """Twin of :func:`~.setup.reciprocal`: ``(R, sA)`` arrays of nonzero
    ``area2``, 1 / |area2| ~ R 2^-(37 + sA)."""
    mag = np.abs(area2)
    top = cfg.AREA_NORM_BITS - 1
    msb = leading_one(mag, cfg.area_width)
    shift = msb - top
    area_n = np.where(shift >= 0, mag >> np.maximum(shift, 0), mag << np.maximum(-shift, 0))
    raw, _ = divide(cfg.recip_dividend, area_n, cfg.divider)
    if (raw >> (cfg.RECIP_WIDTH + 1)).any():
        k = int(np.argmax(raw >> (cfg.RECIP_WIDTH + 1) != 0))
        raise AssertionError(f"reciprocal {raw[k]} of {area_n[k]} out of range")
    over = raw >> cfg.RECIP_WIDTH
    return raw >> over, shift - over


def anchor_vertices_many(values):
    """Twin of :func:`~.setup.anchor_vertices` over the last axis of
    ``values`` (..., 3): ``(lo, hi)`` index arrays, the same ties."""
    a0, a1, a2 = values[..., 0], values[..., 1], values[..., 2]
    lo = np.where((a0 < a1) & (a0 < a2), 0, np.where(a1 < a2, 1, 2))
    hi = np.where((a0 >= a1) & (a0 >= a2), 0, np.where(a1 >= a2, 1, 2))
    return lo, hi


def _round_shift(value, shift):
    """Twin of ``setup._round_shift`` with a shift per element (>= 1)."""
    return (value + np.left_shift(1, shift - 1)) >> shift


def _scaled_round_shift(value, bits, shift):
    """round(value 2^bits / 2^shift) with a shift per element (>= 1): the
    product is not widened where the shift takes the bits off again, so it
    stays within int64."""
    net = shift - bits
    return np.where(net >= 1, _round_shift(value, np.maximum(net, 1)),
                    value << np.maximum(-net, 0))


def gradients_many(cfg, xy, chan, area2):
    """The loop body of :func:`~.setup.setup` up to the gradients, over N
    triangles and every channel: ``(grad_x, grad_y)`` (N, RASTER_CHANNELS),
    modulo 2^(interp.width + 1 + S), of sorted vertices ``xy``, ``chan``
    and nonzero ``area2``."""
    recip, area_shift = reciprocal_many(cfg, area2)
    shift = (cfg.grad_shift_base + area_shift)[:, None]
    if (shift < 1).any():
        raise AssertionError(f"gradient shift {int(shift.min())} below 1")
    bits = cfg.subpixel_bits
    mask1 = (1 << (cfg.interp.width + 1 + bits)) - 1
    dx1, dy1 = (xy[:, 1] - xy[:, 0]).T
    dx2, dy2 = (xy[:, 2] - xy[:, 0]).T
    sign = np.where(area2 > 0, 1, -1)
    da1, da2 = chan[:, 1] - chan[:, 0], chan[:, 2] - chan[:, 0]
    num_x = (sign * dy2)[:, None] * da1 - (sign * dy1)[:, None] * da2
    num_y = (sign * dx1)[:, None] * da2 - (sign * dx2)[:, None] * da1
    recip = recip[:, None]
    return (_scaled_round_shift(num_x * recip, bits, shift) & mask1,
            _scaled_round_shift(num_y * recip, bits, shift) & mask1)


def start_value_many(cfg, values, points, y_start, grad_x, grad_y):
    """Twin of :func:`~.setup.start_value`: ``values`` (N, C, 3) the
    channels of the sorted vertices, ``points`` (N, 3, 2) their (x, y),
    ``y_start`` (N,), the gradients (N, C); the starts (N, C)."""
    lo, hi = anchor_vertices_many(values)
    vl = np.take_along_axis(values, lo[..., None], axis=-1)[..., 0]
    vh = np.take_along_axis(values, hi[..., None], axis=-1)[..., 0]
    xs, ys = points[:, None, :, 0], points[:, None, :, 1]          # (N, 1, 3)
    xl, yl = (np.take_along_axis(np.broadcast_to(p, values.shape), lo[..., None], axis=-1)[..., 0]
              for p in (xs, ys))
    xh, yh = (np.take_along_axis(np.broadcast_to(p, values.shape), hi[..., None], axis=-1)[..., 0]
              for p in (xs, ys))
    one, bits = cfg.subpixel_one, cfg.subpixel_bits
    twice = ((vl + vh) * (1 << (cfg.attr_frac + bits)) + (one - xl - xh) * grad_x
             + ((2 * y_start[:, None] + 1) * one - yl - yh) * grad_y)
    return (twice & ((1 << (cfg.interp.width + 1 + bits)) - 1)) >> (bits + 1)


def setup_many(triangles, cfg=RasterConfig(), origin=(0, 0)):
    """Twin of :func:`~.setup.setup` over N triangles (dicts, or a
    :class:`TriangleArrays`) in the tile at ``origin``: a
    :class:`SetupArrays`; :func:`records` turns it into what
    ``[setup(t, cfg, origin) for t in triangles]`` gives."""
    tris = triangle_arrays(triangles, cfg)
    xy, chan = sort_vertices_many(tris)
    xy = xy - np.asarray(origin, np.int64) * cfg.subpixel_one
    x, y = xy[:, :, 0], xy[:, :, 1]
    dx1, dy1 = x[:, 1] - x[:, 0], y[:, 1] - y[:, 0]
    dx2, dy2 = x[:, 2] - x[:, 0], y[:, 2] - y[:, 0]
    area2 = dx1 * dy2 - dx2 * dy1
    rows = pixel_row(cfg, y)
    y_start, y_end = np.maximum(rows[:, 0], 0), np.minimum(rows[:, 2], cfg.height)
    first, last = cfg.centre_columns          # setup.off_columns
    keep = ((area2 != 0) & (y_start < y_end) & (x.max(axis=1) > first)
            & (x.min(axis=1) <= last))
    # the edges long v0-v2, short v0-v1, short v1-v2 along axis 1
    top = np.array([0, 0, 1])
    bottom = np.array([2, 1, 2])
    edges = edge_start_many(cfg, x[:, top], y[:, top], x[:, bottom] - x[:, top],
                            y[:, bottom] - y[:, top], keep[:, None])

    # a triangle without a record gets area 1, which the reciprocal takes
    safe_area = np.where(keep, area2, 1)
    grad_x, grad_y = gradients_many(cfg, xy, chan, safe_area)
    values = chan.transpose(0, 2, 1)                                  # (N, C, 3)
    start = start_value_many(cfg, values, xy, y_start, grad_x, grad_y)
    mask = (1 << cfg.interp.width) - 1
    channels = np.stack([start, grad_x & mask, grad_y & mask, values.min(axis=-1),
                         values.max(axis=-1)], axis=-1)
    return SetupArrays(keep=keep, y_start=y_start,
                       y_switch=np.clip(rows[:, 1], 0, cfg.height), y_end=y_end,
                       left_long=area2 > 0, edges=edges, channels=channels, tag=tris.tag)


def records(arrays):
    """A :class:`SetupArrays` as a list of :class:`~.setup.SetupRecord`
    (``None`` where a triangle has none), as :func:`~.setup.setup` gives
    them one by one."""
    out = []
    edges, channels = arrays.edges.tolist(), arrays.channels.tolist()
    for t, keep in enumerate(arrays.keep.tolist()):
        if not keep:
            out.append(None)
            continue
        out.append(SetupRecord(
            y_start=int(arrays.y_start[t]), y_switch=int(arrays.y_switch[t]),
            y_end=int(arrays.y_end[t]), left_long=bool(arrays.left_long[t]),
            edges=tuple(Edge(*e) for e in edges[t]),
            channels=tuple(Channel(*c) for c in channels[t]), tag=int(arrays.tag[t])))
    return out


# -- the allocator ------------------------------------------------------------

#: glibc's ``mallopt`` parameters (malloc.h) and the values
#: :func:`keep_freed_memory` sets: arrays up to 32 MiB from the heap, not
#: each from a fresh ``mmap``; up to 256 MiB of freed heap kept.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_MMAP_THRESHOLD, _TRIM_THRESHOLD = 32 << 20, 256 << 20


def keep_freed_memory():
    """Have the C allocator keep the memory of freed arrays for the next
    ones (glibc only; elsewhere a no-op). Returns whether it was set.

    A frame's model makes and frees a few hundred temporary arrays of
    megabytes each. By default glibc gives each one fresh pages from the
    kernel (an ``mmap`` above its threshold, or a heap it trims back), and
    touching them costs a page fault per page (docs/api.md, "Speed", has
    the count). With the memory kept, the pages are reused. This is
    process-wide (the process keeps up to 256 MiB it no
    longer uses), so the library leaves it to the caller; ``hshade`` sets
    it for its own process."""
    import ctypes
    import ctypes.util
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError, TypeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD)
                and mallopt(_M_TRIM_THRESHOLD, _TRIM_THRESHOLD))


# -- the walker ---------------------------------------------------------------

def _wraps(err, inc, den, steps):
    """How many times ``den`` is added back to an edge's error in ``steps``
    rows: each row subtracts ``inc`` (< ``den``) and adds ``den`` when the
    error falls below 0, so c = max(0, ceil((steps inc - err) / den))."""
    return np.maximum(0, -((err - steps * inc) // np.maximum(den, 1)))


def advance_many(edges, steps):
    """Twin of :meth:`~.setup.Edge.advance` applied ``steps`` times (>= 0):
    edges (..., 5) to their states that many rows down, in closed form: x
    moves ``steps`` step + c and the error ``-steps`` inc + c den, c the
    :func:`_wraps`. An edge with no visible row (all zeros) stays zeros."""
    x, err, step, inc, den = (edges[..., i] for i in range(5))
    wraps = _wraps(err, inc, den, steps)
    return np.stack(np.broadcast_arrays(x + steps * step + wraps, err - steps * inc + wraps * den,
                                        step, inc, den), axis=-1)


def _x_after(edges, steps):
    """The ``x`` column of :func:`advance_many`, alone."""
    x, err, step, inc, den = (edges[..., i] for i in range(5))
    return x + steps * step + _wraps(err, inc, den, steps)


@dataclass(frozen=True)
class SpanArrays:
    """The walker's rows with at least one pixel, in its order: ``tri``
    (the index of the triangle in the :class:`SetupArrays`), ``y``, the
    pixels ``xs``..``xe - 1``."""
    tri: np.ndarray
    y: np.ndarray
    xs: np.ndarray
    xe: np.ndarray

    def __len__(self):
        return len(self.tri)


def spans_many(arrays, cfg=RasterConfig()):
    """Twin of :func:`~.raster.spans` over every record of a
    :class:`SetupArrays`: a :class:`SpanArrays`, triangle by triangle, rows
    top down."""
    kept = np.flatnonzero(arrays.keep)
    y_start, y_switch = arrays.y_start[kept], arrays.y_switch[kept]
    counts = arrays.y_end[kept] - y_start
    tri = np.repeat(kept, counts)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    k = np.arange(len(tri), dtype=np.int64) - first                  # rows below y_start
    y = np.repeat(y_start, counts) + k
    # each edge's fields as contiguous rows (3, 5, N), gathered to the rows
    # one field at a time: NumPy's loops then run over rows, not over the
    # five fields of an edge
    fields = np.ascontiguousarray(arrays.edges.transpose(1, 2, 0))

    def x_after(e, steps):                 # _x_after of edge e of each row's triangle
        x, err, step, inc, den = (np.take(f, tri) for f in fields[e])
        return x + steps * step + _wraps(err, inc, den, steps)

    long = x_after(0, k)
    switch = np.repeat(y_switch, counts)
    short = np.where(y < switch, x_after(1, k), x_after(2, y - switch))
    left_long = arrays.left_long[tri]
    xs = np.maximum(np.where(left_long, long, short), 0)
    xe = np.minimum(np.where(left_long, short, long), cfg.width)
    rows = xs < xe
    return SpanArrays(tri=tri[rows], y=y[rows], xs=xs[rows], xe=xe[rows])


def raw_values_many(arrays, tri, x, y, cfg=RasterConfig()):
    """Twin of :func:`~.raster.raw_values`: the interpolators' values at
    pixels ``x``, ``y`` of the records ``tri`` of a :class:`SetupArrays`
    before rounding and clamping, signed: (len(x), RASTER_CHANNELS)."""
    width = cfg.interp.width
    mask = (1 << width) - 1
    chan = arrays.channels[tri]
    row = (chan[:, :, 0] + (y - arrays.y_start[tri])[:, None] * chan[:, :, 2]) & mask
    v = (row + x[:, None] * chan[:, :, 1]) & mask
    return v - ((v >> (width - 1)) << width)


def walk_many(arrays, cfg=RasterConfig()):
    """Twin of :func:`~.raster.walk` over every record of a
    :class:`SetupArrays`: ``(frags, tri)``, the fragment array (columns
    :data:`~.raster.FRAGMENT_FIELDS`) and the index of each fragment's
    triangle, triangle by triangle, rows top down, pixels left to right.

    The channels are computed per row (the row's value at column 0, as the
    walker's accumulator holds it) and then per pixel, with the row's
    numbers gathered to its pixels. Every per-pixel array is a contiguous
    row of one channel (the fragment array is the transpose of a
    field-major block, so each of its columns is contiguous too): NumPy's
    loops over them are several times faster than over the columns of a
    pixel-major array."""
    sp = spans_many(arrays, cfg)
    width, frac = cfg.interp.width, cfg.attr_frac
    mask = (1 << width) - 1
    C = RASTER_CHANNELS
    # (5, C, rows), gathered from a field-major copy: contiguous rows
    chan = np.take(np.ascontiguousarray(arrays.channels.transpose(2, 1, 0)), sp.tri, axis=2)
    counts = sp.xe - sp.xs
    # per row, field-major: the value at column 0, dx, lo, hi, y, tag
    per_row = np.empty((4 * C + 2, len(counts)), np.int64)
    per_row[0:C] = (chan[0] + (sp.y - arrays.y_start[sp.tri]) * chan[2]) & mask
    per_row[C:2 * C], per_row[2 * C:3 * C], per_row[3 * C:4 * C] = chan[1], chan[3], chan[4]
    per_row[4 * C], per_row[4 * C + 1] = sp.y, arrays.tag[sp.tri]
    row = np.repeat(np.arange(len(counts)), counts)                    # each pixel's row
    pix = np.take(per_row, row, axis=1)
    x = np.arange(len(row), dtype=np.int64) - np.take(np.cumsum(counts) - counts - sp.xs, row)
    out = np.empty((len(FRAGMENT_FIELDS), len(x)), np.int64)
    v = out[2:2 + C]
    np.multiply(x, pix[C:2 * C], out=v)
    v += pix[0:C]
    v &= mask
    v -= (v >> (width - 1)) << width
    v += 1 << (frac - 1)
    v >>= frac
    np.maximum(v, pix[2 * C:3 * C], out=v)
    np.minimum(v, pix[3 * C:4 * C], out=v)
    out[0], out[1], out[-1] = x, pix[4 * C], pix[4 * C + 1]
    return out.T, np.take(sp.tri, row)


def rasterize_many(triangles, cfg=RasterConfig(), origin=(0, 0)):
    """Twin of :func:`~.raster.rasterize`: ``(frags, source)``, the same
    arrays, from one :func:`setup_many` and one :func:`walk_many`."""
    return walk_many(setup_many(triangles, cfg, origin), cfg)


