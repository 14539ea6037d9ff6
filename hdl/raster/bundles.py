"""The set-up's lane map and register bundles, in one place.

The set-up issues :data:`~hshade.formats.RASTER_LANES` lanes per triangle,
one a cycle, through one divider and one set of multipliers
(:data:`LANES`):

=====  ===========================  =====================================
lane   on the divider               channel work
=====  ===========================  =====================================
0      R ~ 2^23 / area_n            depth, x gradient
1..3   edge k's dx / dy (its step)  1: depth, y; 2, 3: attr[0], x and y
4..6   edge k's m / dy (its start)  attr[1], x and y; attr[2], x
7      -                            attr[2], y
=====  ===========================  =====================================

Lanes 0 and 7 carry the triangle's own fields (x0, the rows, the tag) in
the place of an edge's. The bundles are the registers whose widths follow
the configuration, one struct a step.
"""

from dataclasses import dataclass
from functools import lru_cache
from types import SimpleNamespace

from amaranth.hdl import Signal, Mux, signed, unsigned
from amaranth.lib import data
from amaranth.lib.data import StructLayout, ArrayLayout, UnionLayout

from ...formats import TILE_XY, RASTER_CHANNELS, RASTER_LANES


__all__ = ["LaneMap", "LANES", "Lane", "ANCHOR_FIELDS", "setup_bundles", "bundle", "skid_bundle"]


@dataclass(frozen=True)
class LaneMap:
    """What each lane computes. On the divider: the area's reciprocal
    (``reciprocal``), edge k's per-row step (``edge_step[k]``) and its
    state at its first visible row (``edge_start[k]``); ``rows`` carries
    the triangle's rows. Channel c's gradient along axis a (0: x, 1: y) is
    lane 2c + a (:meth:`channel`)."""
    reciprocal: int = 0
    edge_step: tuple = (1, 2, 3)
    edge_start: tuple = (4, 5, 6)
    rows: int = RASTER_LANES - 1

    def __post_init__(self):
        divider = [self.reciprocal, *self.edge_step, *self.edge_start, self.rows]
        if sorted(divider) != list(range(RASTER_LANES)):
            raise ValueError(f"the divider's lanes {divider} must be 0..{RASTER_LANES - 1} once each")
        edges = [*self.edge_step, *self.edge_start]
        if edges != list(range(edges[0], edges[0] + 6)):
            # the issuer tells an edge lane by a range compare
            raise ValueError(f"the edges' lanes {edges} must follow each other")
        if 2 * RASTER_CHANNELS != RASTER_LANES:
            raise ValueError("a lane per channel and axis: RASTER_LANES must be 2 RASTER_CHANNELS")

    @staticmethod
    def channel(c, axis):
        """The lane of channel ``c``'s gradient along ``axis`` (0: x, 1: y)."""
        return 2 * c + axis


#: The set-up's lane map.
LANES = LaneMap()


class Lane(data.Struct):
    """A lane's number, and whether the step holds one."""
    valid: 1
    lane: range(RASTER_LANES)


def _edge_bundles(cfg):
    """The edge lanes' bundles, whose widths follow the vertex format."""
    term = cfg.edge_term.shape
    return SimpleNamespace(
        # an edge has a visible row; the rows it skips above the viewport
        # and the first row's centre below the top vertex, doubled, T0; it
        # has more than one row (else it is never stepped: step 0)
        visibility=StructLayout({"vis": 1, "skip": unsigned(cfg.skip_width),
                                 "t0": unsigned(cfg.subpixel_bits + 1), "multi": 1}),
        # an edge lane's fields beside the divider: the dividend (signed),
        # dy, the whole pixels of the edge's top x, its visibility
        side=StructLayout({"num": signed(cfg.divider.a_width + 1), "dy": term,
                           "xi": TILE_XY.shape, "vis": 1}),
        # a lane's result: an edge's per-row step (lanes 1..3) or its state
        # at its first visible row (lanes 4..6)
        result=UnionLayout({
            "step": StructLayout({"step": cfg.edge_step.shape, "inc": term, "den": term}),
            "start": StructLayout({"x": cfg.edge_x.shape, "err": term})}))


#: The start value's factor in a channel lane: -x0 or y_start - y0, and
#: v1's and v2's offsets from v0 on the lane's axis.
ANCHOR_FIELDS = ("base", "d1", "d2")


@lru_cache(maxsize=None)
def setup_bundles(cfg):
    """The bundles whose widths follow the configuration."""
    delta = signed(cfg.delta_width)
    chan_s = signed(cfg.channel_width)
    row = unsigned(cfg.row_width)
    term, skip, xy = cfg.edge_term.shape, unsigned(cfg.skip_width), cfg.tile_xy.shape
    anchor = dict(zip(ANCHOR_FIELDS, (signed(cfg.tile_xy.width + 1), delta, delta)))
    edges = _edge_bundles(cfg)
    tri0 = StructLayout({"ashift": signed(6), "left_long": 1, "tag": unsigned(cfg.tag_width)})
    tri7 = StructLayout({"y_start": row, "y_switch": row, "y_end": row})
    return SimpleNamespace(
        # triangle step 2: the sorted vertices' geometry, and channel values
        geo=StructLayout({
            **{k: xy for k in ("x0", "y0", "x1", "y1")},
            **{k: delta for k in ("dx1", "dy1", "dx2", "dy2", "dx12", "dy12")},
            **{k: TILE_XY.shape for k in ("r0", "r1", "r2")}, "off_x": 1}),
        vals=ArrayLayout(ArrayLayout(chan_s, 3), RASTER_CHANNELS),
        # lane step 0: the edge's operands; lanes 0 and 7's triangle fields; the channel
        op=StructLayout({"xt": xy, "dx": delta, "dy": term, "vis": 1, "skip": skip,
                         "t0": unsigned(cfg.subpixel_bits + 1), "multi": 1, "jump": 1,
                         "area_n": unsigned(cfg.AREA_NORM_BITS)}),
        tri0=tri0, tri7=tri7,
        chan=StructLayout({"a": ArrayLayout(chan_s, 3), "u": delta, "v": delta, "axis": 1,
                           "flip": 1, **anchor}),
        # lane step 1
        op1=StructLayout({"dterm": signed(cfg.delta_width + cfg.subpixel_bits + 1),
                          "dx": delta, "dy": term, "xi": TILE_XY.shape, "vis": 1, "multi": 1,
                          "jump": 1}),
        chan1=StructLayout({"a": ArrayLayout(chan_s, 3), "lt01": 1, "lt02": 1, "lt12": 1,
                            "da1": signed(cfg.channel_delta_width),
                            "da2": signed(cfg.channel_delta_width),
                            "u": delta, "v": delta, "axis": 1, "flip": 1, **anchor}),
        # lane step 2 on: an edge lane's or lanes 0 and 7's side fields; the
        # channel's values kept for the start value
        side=UnionLayout({"edge": edges.side, "tri0": tri0, "tri7": tri7}),
        visibility=edges.visibility, result=edges.result,
        keep=StructLayout({"asum": signed(cfg.channel_width + 1), "ext": chan_s, "axis": 1,
                           "factor": signed(cfg.start_factor_width)}),
    )


def bundle(stage, layout, fields, *, name, control=False):
    """Register ``fields`` (a dict) as one struct of ``layout`` (data unless
    ``control``, see :class:`~hshade.hdl.pipeline.Stage`), at the step
    after theirs."""
    sig = Signal(layout, name=stage.full_name(name), reset_less=not control)
    with stage.m.If(stage.advance):
        stage.m.d.sync += [sig[k].eq(v) for k, v in fields.items()]
    return stage.made(sig, *(v for v in fields.values() if not isinstance(v, int)))


def skid_bundle(stage, held, layout, fields, *, name, control=False):
    """Like :func:`bundle`, for a stage's input register fed through a
    skid register (``held``, set and cleared by the caller): when the stage
    advances it loads the waiting copy if one is held, else ``fields``; when
    it does not and nothing is held, ``fields`` are parked in the copy. The
    register is the stage's step 0."""
    m = stage.m
    sig = Signal(layout, name=name, reset_less=not control)
    copy = Signal(layout, name=f"{name}_skid", reset_less=True)
    fresh = Signal(layout, name=f"{name}_in")
    m.d.comb += [fresh[k].eq(v) for k, v in fields.items()]
    with m.If(stage.advance):
        m.d.sync += sig.eq(Mux(held, copy.as_value(), fresh.as_value()))
    with m.Elif(~held):
        m.d.sync += copy.eq(fresh)
    return stage.mark(sig, 0)
