"""Model of :mod:`hshade.hdl.raster.walker`: set-up records to fragments.

The walker takes the rows of a record from ``y_start`` down to ``y_end - 1``;
on each it covers the pixels from the left edge's column to the right
edge's, clipped to the viewport, left to right. A channel's value at pixel
(x, y) is ``start + (y - y_start) dy + x dx`` modulo 2^interp.width (the
RTL accumulates it: ``dy`` per row, ``x dx`` once per span, ``dx`` per
pixel), rounded half up to an integer and clamped to the vertices' range.
"""

import numpy as np

from ..formats import RasterConfig, RASTER_ATTRS, RASTER_CHANNELS


__all__ = ["FRAGMENT_FIELDS", "spans", "walk", "raw_values", "fragment_payloads"]

#: Columns of a fragment array: x, y, z, attr0..2, tag.
FRAGMENT_FIELDS = ("x", "y", "z", "a0", "a1", "a2", "tag")


def _channel_out(raw, chan, cfg):
    """Signed raw interp values to the rounded (half up), clamped integer."""
    frac = cfg.attr_frac
    return np.clip((raw + (1 << (frac - 1))) >> frac, chan.lo, chan.hi)


def spans(rec, cfg=RasterConfig()):
    """The walker's rows of one record: ``(y, xs, xe)`` for each row with at
    least one pixel, the pixels xs..xe-1, top to bottom."""
    long, short = rec.edges[0], rec.edges[1] if rec.y_start < rec.y_switch else rec.edges[2]
    for y in range(rec.y_start, rec.y_end):
        left, right = (long, short) if rec.left_long else (short, long)
        xs, xe = max(left.x, 0), min(right.x, cfg.width)
        if xs < xe:
            yield y, xs, xe
        long = long.advance()
        short = rec.edges[2] if y + 1 == rec.y_switch else short.advance()


def walk(rec, cfg=RasterConfig()):
    """The fragments of one record: an int64 array, one row per fragment,
    columns :data:`FRAGMENT_FIELDS`, in the walker's order."""
    rows = []
    for y, xs, xe in spans(rec, cfg):
        x = np.arange(xs, xe, dtype=np.int64)
        out = np.empty((len(x), len(FRAGMENT_FIELDS)), np.int64)
        out[:, 0], out[:, 1], out[:, -1] = x, y, rec.tag
        raw = raw_values(rec, x, np.full(len(x), y), cfg)
        for c, chan in enumerate(rec.channels):
            out[:, 2 + c] = _channel_out(raw[:, c], chan, cfg)
        rows.append(out)
    if not rows:
        return np.zeros((0, len(FRAGMENT_FIELDS)), np.int64)
    return np.concatenate(rows)


def raw_values(rec, x, y, cfg=RasterConfig()):
    """The interpolators' values at pixels ``x``, ``y`` before rounding and
    clamping, raw ``interp`` numbers (signed): an array (len(x),
    RASTER_CHANNELS). Modulo 2^interp.width this is the walker's sum
    ``start + (y - y_start) dy + x dx``; at a covered pixel it is the value."""
    width = cfg.interp.width
    mask = (1 << width) - 1
    x, y = np.asarray(x, np.int64), np.asarray(y, np.int64)
    out = np.empty((len(x), RASTER_CHANNELS), np.int64)
    for c, chan in enumerate(rec.channels):
        row = (chan.start + (y - rec.y_start) * chan.dy) & mask
        v = (row + x * chan.dx) & mask
        out[:, c] = np.where(v >> (width - 1), v - (1 << width), v)
    return out


def fragment_payloads(frags):
    """A fragment array to the dicts the stream harness returns."""
    return [{"x": int(f[0]), "y": int(f[1]), "z": int(f[2]),
             "attr": [int(f[3 + k]) for k in range(RASTER_ATTRS)], "tag": int(f[6])}
            for f in frags]
