"""The rasterizer's records and layouts: a triangle as the set-up takes it,
an edge's DDA state, a channel's plane, the set-up's record, a row's span
and a fragment, with widths from :class:`~hshade.formats.RasterConfig`.
:data:`RECORD_PARTS` names the step of the set-up that makes each record
field, for a mismatch to point at it."""

import re

from amaranth.hdl import signed, unsigned
from amaranth.lib.data import StructLayout, ArrayLayout

from ...formats import SCREEN_DEPTH, ATTR, RASTER_ATTRS, RASTER_CHANNELS


__all__ = ["screen_vertex_layout", "tile_vertex_layout", "edge_layout", "screen_triangle_layout",
           "channel_layout", "record_layout", "span_layout", "fragment_layout",
           "RECORD_PARTS", "record_part"]


def _vertex(position):
    return StructLayout({"x": position.shape, "y": position.shape, "z": SCREEN_DEPTH.shape,
                         "attr": ArrayLayout(ATTR.shape, RASTER_ATTRS)})


def screen_vertex_layout(cfg):
    """A vertex of the triangle stream, its position in ``cfg.screen``."""
    return _vertex(cfg.screen)


def tile_vertex_layout(cfg):
    """A vertex in the set-up, in the tile's coordinates (the vertex less
    the tile origin, ``cfg.tile_xy``)."""
    return _vertex(cfg.tile_xy)


def edge_layout(cfg):
    """An edge's DDA state (see :class:`hshade.model.setup.Edge`)."""
    term = cfg.edge_term.shape
    return StructLayout({"x": cfg.edge_x.shape, "err": term, "step": cfg.edge_step.shape,
                         "inc": term, "den": term})


def screen_triangle_layout(cfg):
    """A triangle as the set-up takes it: three vertices in ``cfg.screen``
    and a tag."""
    return StructLayout({"v": ArrayLayout(screen_vertex_layout(cfg), 3),
                         "tag": unsigned(cfg.tag_width)})


def channel_layout(cfg):
    k = cfg.interp.width
    return StructLayout({"start": unsigned(k), "dx": unsigned(k), "dy": unsigned(k),
                         "lo": signed(cfg.channel_width), "hi": signed(cfg.channel_width)})


def record_layout(cfg):
    row = unsigned(cfg.row_width)
    return StructLayout({
        "y_start": row, "y_switch": row, "y_end": row, "left_long": 1,
        "edge": ArrayLayout(edge_layout(cfg), 3),
        "chan": ArrayLayout(channel_layout(cfg), RASTER_CHANNELS),
        "tag": unsigned(cfg.tag_width),
    })


#: The part of the set-up that makes each field of a record (the step
#: functions of :mod:`.triangle` and :mod:`.lanes`), for a mismatch to name it (:func:`record_part`).
RECORD_PARTS = {
    "y_start": "triangle._differences and triangle._area (the rows: first visible, switch, past last)",
    "y_switch": "triangle._differences and triangle._area (the rows: first visible, switch, past last)",
    "y_end": "triangle._differences and triangle._area (the rows: first visible, switch, past last)",
    "left_long": "triangle._area (the sign of the area)",
    "tag": "triangle._sort (the triangle's tag, carried to the record)",
    "edge.x": "lanes._edge_result (the edge lanes' start column, lanes 4..6)",
    "edge.err": "lanes._edge_result (the edge lanes' start error term, lanes 4..6)",
    "edge.step": "lanes._edge_result (the divider's quotient floored, lanes 1..3)",
    "edge.inc": "lanes._edge_result (the division's remainder, lanes 1..3)",
    "edge.den": "lanes._edge_result (the edge's dy, lanes 1..3)",
    "chan.dx": "lanes._gradient (x lanes: the numerator times the area's reciprocal)",
    "chan.dy": "lanes._gradient (y lanes: the numerator times the area's reciprocal)",
    "chan.start": "lanes._start_value (the two lanes' shares of the value at column 0)",
    "chan.lo": "lanes._channel_ends (x lanes: the smallest vertex value)",
    "chan.hi": "lanes._channel_ends (y lanes: the largest vertex value)",
}


def record_part(path):
    """The part of the set-up that makes record field ``path`` (as
    :func:`hshade.sim.engines.harness.field_differences` names it, e.g.
    ``chan[1].dy``), or None."""
    return RECORD_PARTS.get(re.sub(r"\[\d+\]", "", path))


def fragment_layout(cfg):
    return StructLayout({
        "x": unsigned(cfg.x_width), "y": unsigned(cfg.y_width), "z": SCREEN_DEPTH.shape,
        "attr": ArrayLayout(ATTR.shape, RASTER_ATTRS), "tag": unsigned(cfg.tag_width),
    })


def span_layout(cfg):
    """A row's span between the clip and pixel steps: its row, first and
    end columns, each channel's value at the first column and its
    per-column step, the channels' ranges, the tag."""
    k = cfg.interp.width
    return StructLayout({
        "y": unsigned(cfg.y_width), "xs": unsigned(cfg.x_width),
        "xe": unsigned(cfg.column_width),
        "v": ArrayLayout(unsigned(k), RASTER_CHANNELS),
        "dx": ArrayLayout(unsigned(k), RASTER_CHANNELS),
        "lo": ArrayLayout(signed(cfg.channel_width), RASTER_CHANNELS),
        "hi": ArrayLayout(signed(cfg.channel_width), RASTER_CHANNELS),
        "tag": unsigned(cfg.tag_width),
    })
