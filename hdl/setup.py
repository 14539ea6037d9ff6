"""Triangle set-up: a triangle to the record the span walker takes.

The set-up sorts the vertices by y, computes the three edges' exact DDA
states at their first visible row and each channel's plane equation (depth
and three attributes), with every division in the log-space divider
(:mod:`hshade.hdl.divider`). Its model twin is :mod:`hshade.model.setup`,
which documents the arithmetic; ``docs/raster.md`` derives it.

Structure: a triangle pipeline (sort, differences, area, normalization)
holds each triangle for ``RASTER_LANES`` = 8 cycles while it issues eight
*lanes* into a lane pipeline, one per cycle, through **one divider** and one
set of multipliers:

=====  ===========================  =====================================
lane   on the divider               channel work
=====  ===========================  =====================================
0      R ~ 2^23 / area_n            depth, x gradient
1..3   edge k's dx / dy (its step)  1: depth, y; 2, 3: attr[0], x and y
4..6   edge k's m / dy (its start)  attr[1], x and y; attr[2], x
7      -                            attr[2], y
=====  ===========================  =====================================

Lane 0's reciprocal is caught in a register at the step after the divider
for the lanes behind it; lanes 0 and 7 carry the triangle's own fields (x0,
the rows, the tag) in the place of an edge's. The lanes are gathered into
the record register, lane by lane. Both pipelines are global-stall: the
lanes advance when the record register is free or being taken, the triangle
steps when their last step is empty or has issued its last lane. A skid
register in front of the lanes' first step takes a lane while they stall,
so the triangle steps' enable does not wait for the lanes' one.

Each pipeline is a :class:`~hshade.hdl.pipeline.Stage` on its own enable:
the triangle's input is its step 0, the issued lane (the skid register's
output) the lane stage's. Values are read at a later step through the
builder (``stage[v]``, ``stage.at(v, k)``), which builds their delays, so
``TRIANGLE_STAGES`` and ``LANE_STAGES`` are the steps of the two stages'
outputs, read from a build (:func:`setup_stages`), and ``SETUP_LATENCY``
follows from them (:func:`setup_latency`). The reciprocal and its shift,
loaded when lane 0 passes and read by the lanes behind it, are registers
the builder holds, not places on a step.
"""

from functools import lru_cache
import re
from types import SimpleNamespace

from amaranth.hdl import Module, Signal, Mux, Cat, Const, signed, unsigned
from amaranth.lib import data, wiring, stream
from amaranth.lib.data import StructLayout, ArrayLayout, UnionLayout
from amaranth.lib.wiring import In, Out

from ..formats import (RasterConfig, TILE_XY, SCREEN_DEPTH, ATTR, RASTER_ATTRS, RASTER_CHANNELS,
                       RASTER_LANES, unsigned_width)
from .arith import groups, leading_one, mul_terms, sum_mod
from .divider import divider_datapath
from .layouts import TILE_ORIGIN
from .pipeline import Stage, can_take, field_registers, load_ahead, measure


__all__ = ["vertex_layout", "tile_vertex_layout", "edge_layout", "triangle_layout",
           "channel_layout", "record_layout",
           "TRIANGLE_STAGES", "LANE_STAGES", "SETUP_LATENCY", "setup_latency", "setup_stages",
           "build_setup", "TriangleSetup", "RECORD_PARTS", "record_part"]

def _vertex(position):
    return StructLayout({"x": position.shape, "y": position.shape, "z": SCREEN_DEPTH.shape,
                         "attr": ArrayLayout(ATTR.shape, RASTER_ATTRS)})


def vertex_layout(cfg):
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


def setup_latency(triangle_stages, lane_stages):
    """Cycles from a triangle taken to its record valid, with no stall, for
    triangle and lane stages of those latencies: the triangle steps, the
    lane stage's input register, the lane steps after it, the seven cycles
    by which the last lane is issued after the first, the record
    register. (Two stages on two enables: each knows its own steps, and
    this is how they follow each other.)"""
    return triangle_stages + 1 + lane_stages + (RASTER_LANES - 1) + 1


@lru_cache(maxsize=None)
def setup_stages(cfg):
    """``(TRIANGLE_STAGES, LANE_STAGES)`` of a configuration: the steps of
    the triangle stage's outputs (from the input at step 0) and of the lane
    stage's (from the issued lane at step 0), from a build on a throw-away
    module (:func:`~hshade.hdl.pipeline.measure`)."""
    def build(m):
        return build_setup(m, cfg, stream.Signature(triangle_layout(cfg)).create(),
                           stream.Signature(record_layout(cfg)).create())
    built = measure(build)
    return built.triangle.latency, built.lanes.latency


def __getattr__(name):
    # the set-up's latency constants, built on first use, for the default
    # configuration (every configuration has the same steps:
    # tests/test_schedule.py)
    if name in ("TRIANGLE_STAGES", "LANE_STAGES", "SETUP_LATENCY"):
        triangle, lanes = setup_stages(RasterConfig())
        return {"TRIANGLE_STAGES": triangle, "LANE_STAGES": lanes,
                "SETUP_LATENCY": setup_latency(triangle, lanes)}[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def triangle_layout(cfg):
    return StructLayout({"v": ArrayLayout(vertex_layout(cfg), 3), "tag": unsigned(cfg.tag_width)})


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
#: functions below), for a mismatch to name it (:func:`record_part`).
RECORD_PARTS = {
    "y_start": "_differences and _area (the rows: first visible, switch, past last)",
    "y_switch": "_differences and _area (the rows: first visible, switch, past last)",
    "y_end": "_differences and _area (the rows: first visible, switch, past last)",
    "left_long": "_area (the sign of the area)",
    "tag": "_sort (the triangle's tag, carried to the record)",
    "edge.x": "_edge_result (the edge lanes' start column, lanes 4..6)",
    "edge.err": "_edge_result (the edge lanes' start error term, lanes 4..6)",
    "edge.step": "_edge_result (the divider's quotient floored, lanes 1..3)",
    "edge.inc": "_edge_result (the division's remainder, lanes 1..3)",
    "edge.den": "_edge_result (the edge's dy, lanes 1..3)",
    "chan.dx": "_gradient (x lanes: the numerator times the area's reciprocal)",
    "chan.dy": "_gradient (y lanes: the numerator times the area's reciprocal)",
    "chan.start": "_start_value (the two lanes' shares of the value at column 0)",
    "chan.lo": "_channel_ends (x lanes: the smallest vertex value)",
    "chan.hi": "_channel_ends (y lanes: the largest vertex value)",
}


def record_part(path):
    """The part of the set-up that makes record field ``path`` (as
    :func:`hshade.sim.harness.field_differences` names it, e.g.
    ``chan[1].dy``), or None."""
    return RECORD_PARTS.get(re.sub(r"\[\d+\]", "", path))


# -- the set-up's register bundles, in one place ---------------------------------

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
def _layouts(cfg):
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


def _bundle(stage, layout, fields, *, name, control=False):
    """Register ``fields`` (a dict) as one struct of ``layout`` (data unless
    ``control``, see :class:`~hshade.hdl.pipeline.Stage`), at the step
    after theirs."""
    sig = Signal(layout, name=stage.full_name(name), reset_less=not control)
    with stage.m.If(stage.advance):
        stage.m.d.sync += [sig[k].eq(v) for k, v in fields.items()]
    return stage.made(sig, *(v for v in fields.values() if not isinstance(v, int)))


def _skid_bundle(stage, held, layout, fields, *, name, control=False):
    """Like :func:`_bundle`, for a stage's input register fed through a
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


def _fix(approx, rem, den):
    """One step of correction of an approximate integer quotient to the
    floor: ``(quotient, remainder)`` with 0 <= remainder < den."""
    low, high = rem < 0, rem >= den
    quot = Mux(low, approx - 1, Mux(high, approx + 1, approx))
    rem = Mux(low, rem + den, Mux(high, rem - den, rem))
    return quot, rem


def extremes(lt01, lt02, lt12, values):
    """Of three vertices' ``values``, those of the vertex with a channel's
    smallest value and of the one with its largest, chosen by the channel's
    three comparisons (``lt01`` = a0 < a1, ...): never the same vertex, ties
    or not (:func:`hshade.model.setup.anchor_vertices`)."""
    v0, v1, v2 = values
    low = Mux(lt01 & lt02, v0, Mux(lt12, v1, v2))
    high = Mux(~lt01 & ~lt02, v0, Mux(~lt12, v1, v2))
    return low, high


def anchor_factor(base, d_low, d_high, one, width):
    """A lane's factor of its gradient in twice the start value: twice the
    distance along the lane's axis (vertex units, ``one`` to a pixel) from
    the channel's anchor (the midpoint of the edge between its smallest and
    largest vertices) to the centre of column 0 (x lanes) or of row y_start
    (y lanes), 2 base + P - d_low - d_high, with ``base`` -x0 or y_start P -
    y0 and ``d_*`` the two vertices' offsets from v0 on the axis (0 for v0
    itself). Its value fits ``width`` signed bits, so it is computed modulo
    2^width."""
    return ((base << 1) + one - d_low - d_high)[:width].as_signed()


def start_share(stage, factor, grad, base, width):
    """A lane's share of twice the start value, modulo 2^width, three steps
    on: base + factor * grad, the product in logic (shift and add, no DSP
    block): partial products in runs of four, their pairs, their sum."""
    terms = mul_terms(factor, grad, width, a_signed=True)
    with stage.step("parts"):
        parts = [stage.reg(sum_mod(grp, width), name=f"part{k}")
                 for k, grp in enumerate(groups(terms, 4))]
        base = stage.reg(base, name="base", shape=unsigned(width))
    with stage.step("pairs"):
        pairs = [stage.reg(sum_mod(grp, width), name=f"pair{k}")
                 for k, grp in enumerate(groups(parts, 2))]
        base = stage.reg(base, name="base")
    with stage.step("sum"):
        return stage.reg(sum_mod([base] + pairs, width), name="share")


class TriangleSetup(wiring.Component):
    """Triangle set-up for the scanline rasterizer: a triangle in, its
    record out (none for a triangle with no pixel to walk).

    Parameters
    ----------
    cfg : RasterConfig, or its parameters as keywords (the viewport
        ``width``, ``height``; ``tag_width``; ``attr_frac``; the divider's
        ``table_size``, ``log_frac``, ``mant_frac``; ``subpixel_bits``, the
        positions' fractional bits)
    ready_ahead : bool
        The consumer tells ``o.ready`` a cycle ahead, on ``o_ready_next``
        (the walker's record buffer can, :class:`~hshade.hdl.raster.SpanWalker`):
        the lanes' enable, which some 3,000 flip-flops read, is then a
        register loaded with its next value instead of logic after
        ``o.ready``. (The triangle steps' enable, ``i.ready``, is always
        such a register.)

    Members
    -------
    i : In(stream.Signature(triangle_layout(cfg)))
        Three vertices (x, y, z, attr[3]) and a tag.
    o : Out(stream.Signature(record_layout(cfg)))
        The record, as :func:`hshade.model.setup.setup` computes it, in
        the tile's coordinates.
    origin : In(TILE_ORIGIN)
        The frame pixel at the tile's top-left corner (``x``, ``y``,
        0..2047), taken with each triangle: the set-up draws the
        ``width`` x ``height`` window of the frame there, as
        :func:`hshade.model.setup.setup` with that ``origin``.
    o_ready_next : In(1), with ``ready_ahead``
        ``o.ready`` on the next cycle, as a function of this cycle's state.
    busy : Out(1)
        A triangle is in the set-up.
    """
    def __init__(self, cfg=None, *, ready_ahead=False, **params):
        self.cfg = cfg = RasterConfig(**params) if cfg is None else cfg
        if not isinstance(ready_ahead, bool):
            raise TypeError(f"ready_ahead must be a bool, not {ready_ahead!r}")
        self.ready_ahead = ready_ahead
        members = {
            "i": In(stream.Signature(triangle_layout(cfg))),
            "o": Out(stream.Signature(record_layout(cfg))),
            "origin": In(TILE_ORIGIN),
            "busy": Out(1),
        }
        if ready_ahead:
            members["o_ready_next"] = In(1)
        super().__init__(members)

    #: A triangle is taken every RASTER_LANES cycles at most.
    initiation_interval = RASTER_LANES

    @property
    def latency(self):
        """Cycles from a triangle taken to its record valid, with no stall
        (:func:`setup_latency` of the built stages)."""
        return setup_latency(*setup_stages(self.cfg))

    def elaborate(self, platform):
        m = Module()
        ready_next = self.o_ready_next if self.ready_ahead else None
        built = build_setup(m, self.cfg, self.i, self.o, origin=self.origin, platform=platform,
                            ready_next=ready_next)
        m.d.comb += self.busy.eq(built.busy)
        return m


def build_setup(m, cfg, tri_in, rec_out, *, origin=None, platform=None, ready_next=None):
    """Build the set-up into module ``m`` between streams ``tri_in``
    (triangles) and ``rec_out`` (records), with ``origin`` and
    ``ready_next`` as :class:`TriangleSetup`'s ``origin`` (None: the
    frame's (0, 0)) and ``o_ready_next`` (or None). Returns a
    namespace of ``busy``, the busy signal, and ``triangle`` and ``lanes``,
    the two :class:`~hshade.hdl.pipeline.Stage` objects (their latencies:
    :func:`setup_stages`; their schedules:
    :func:`~hshade.hdl.pipeline.schedule_of`)."""
    lay = _layouts(cfg)
    t_adv, l_adv = Signal(init=1, name="tri_adv"), Signal(init=1, name="lane_adv")
    tstage, lstage = Stage(m, t_adv, platform=platform), Stage(m, l_adv, platform=platform)

    if origin is None:
        origin = Signal(TILE_ORIGIN, name="no_origin")
    tri = _sort(tstage, cfg, tri_in, origin)
    tri = _differences(tstage, cfg, lay, tri)
    tri = _area(tstage, cfg, lay, tri)
    tri = _normalize(tstage, cfg, tri)
    tri = _triangle_out(tstage, tri)

    issuer = _lane_counter(m, tri, t_adv, l_adv, platform)
    m.d.comb += tri_in.ready.eq(t_adv)
    lanes = _issue_lanes(lstage, cfg, lay, tri, issuer)
    first = _lane_first(lstage, cfg, lay, lanes)
    ops = _divider_operands(lstage, cfg, lay, first)
    keep = _channel_ends(lstage, cfg, lay, first)
    quot, _ = divider_datapath(cfg.divider, lstage, ops.div_a, ops.div_b, name="div")

    edge = _edge_result(lstage, cfg, quot, ops)
    grad = _gradient(lstage, cfg, quot, ops)
    share = _start_value(lstage, cfg, grad, keep)
    out = SimpleNamespace(**lstage.outputs({"side": ops.side, "keep": keep, "grad": grad,
                                            "share": share, "edge": edge}),
                          lane=lstage.at(ops.lane, lstage.latency, name="lane", control=True))
    _gather(m, cfg, rec_out, l_adv, out, ready_next, platform)
    busy = _busy(m, tri_in, rec_out, tri, tstage.latency + lstage.latency // RASTER_LANES + 3)
    return SimpleNamespace(busy=busy, triangle=tstage, lanes=lstage)


# -- the triangle steps --------------------------------------------------------

def _tile_vertex(cfg, v, origin):
    """Vertex ``v`` in the tile's coordinates: its position less the tile's
    ``origin`` (whole pixels), its depth and attributes as they are."""
    bits, width = cfg.subpixel_bits, cfg.tile_xy.width
    return Cat((v.x - (origin.x << bits))[:width], (v.y - (origin.y << bits))[:width],
               v.z, v.attr)


def _sort(stage, cfg, tri_in, origin):
    """Steps 1 and 2: the order of the vertices' y (ties by input
    position), with the vertices moved to the tile's coordinates beside it
    (a translation keeps the order); then the vertices sorted by it. Marks
    the input, the origin, the tag and the valid bit at step 0."""
    tri = stage.mark(tri_in.payload, 0)
    origin = stage.mark(origin, 0)
    verts = [tri.v[k] for k in range(3)]
    with stage.step("order"):
        raw = [stage.reg(_tile_vertex(cfg, v, origin), name=f"v{k}",
                         shape=tile_vertex_layout(cfg)) for k, v in enumerate(verts)]
        before = {(j, k): stage.reg(verts[j].y <= verts[k].y, name=f"before{j}{k}")
                  for j in range(3) for k in range(j + 1, 3)}

    def is_before(j, k):
        return before[(j, k)] if j < k else ~before[(k, j)]
    with stage.step("sort"):
        ranks = [sum(is_before(j, k) for j in range(3) if j != k) for k in range(3)]
        srt = [stage.reg(Mux(ranks[0] == k, raw[0], Mux(ranks[1] == k, raw[1], raw[2])),
                         name=f"v{k}", shape=tile_vertex_layout(cfg)) for k in range(3)]
    return SimpleNamespace(v=srt, tag=tri.tag, valid=stage.mark(tri_in.valid, 0))


def pixel_row(cfg, y):
    """The first pixel row whose centre is at or below ``y`` (vertex units),
    ceil(y / P - 1/2) (:func:`hshade.model.setup.pixel_row`)."""
    return (((y << 1) + (cfg.subpixel_one - 1)) >> (cfg.subpixel_bits + 1))[:TILE_XY.width]


def _differences(stage, cfg, lay, tri):
    """Step 3: the differences, pixel rows and bounding box of the sorted
    vertices; each vertex's channel values (depth, widened to signed, then
    the attributes)."""
    v0, v1, v2 = tri.v
    x0, y0, x1, y1, x2, y2 = v0.x, v0.y, v1.x, v1.y, v2.x, v2.y
    # every vertex at or left of column 0's centre, or right of the last
    # column's: no centre inside, nor on a left edge
    # (:func:`hshade.model.setup.off_columns`)
    left, right = cfg.centre_columns
    with stage.step("differences"):
        geo = _bundle(stage, lay.geo, {
            "x0": x0, "y0": y0, "x1": x1, "y1": y1,
            "dx1": x1 - x0, "dy1": y1 - y0, "dx2": x2 - x0, "dy2": y2 - y0,
            "dx12": x2 - x1, "dy12": y2 - y1,
            "r0": pixel_row(cfg, y0), "r1": pixel_row(cfg, y1), "r2": pixel_row(cfg, y2),
            "off_x": ((x0 <= left) & (x1 <= left) & (x2 <= left))
                     | ((x0 > right) & (x1 > right) & (x2 > right)),
        }, name="geo")
        vals = Signal(lay.vals, name=stage.full_name("vals"), reset_less=True)
        with stage.m.If(stage.advance):
            for k, v in enumerate(tri.v):
                stage.m.d.sync += vals[0][k].eq(Cat(v.z, Const(0, 1)).as_signed())
                stage.m.d.sync += [vals[1 + a][k].eq(v.attr[a]) for a in range(RASTER_ATTRS)]
        stage.made(vals, *tri.v)
    return SimpleNamespace(geo=geo, vals=vals, tag=tri.tag, valid=tri.valid)


def _clamp_row(cfg, row):
    return Mux(row < 0, 0, Mux(row > cfg.height, cfg.height, row))


def _area(stage, cfg, lay, tri):
    """Steps 4 and 5: the area's products, the rows (first visible,
    switch, past last), the edges' visibility, the rows they skip above the
    viewport and their first rows' offsets from their top vertices; then
    the area, its negation (for its magnitude a step later) and the empty
    flag."""
    g = tri.geo
    one = cfg.subpixel_one
    with stage.step("products"):
        edges = []
        for e, (yt, rt, rb) in enumerate([(g.y0, g.r0, g.r2), (g.y0, g.r0, g.r1),
                                          (g.y1, g.r1, g.r2)]):
            # a visible row: max(rt, 0) < min(rb, height), as compares side by
            # side; T0, the first row's centre below the top vertex, doubled
            edges.append(_bundle(stage, lay.visibility, {
                "vis": (rt < rb) & (rb > 0) & (rt < cfg.height),
                "skip": Mux(rt < 0, -rt, 0),
                "t0": (one - (yt << 1))[:cfg.subpixel_bits + 1],
                "multi": rb > rt + 1,
            }, name=f"edge{e}"))
        p1 = stage.product(g.dx1, g.dy2, name="p1")
        p2 = stage.product(g.dx2, g.dy1, name="p2")
        # the rows are in order, so the switch row clamped to the viewport is
        # also clamped to the triangle's visible rows
        y_start = stage.reg(Mux(g.r0 < 0, 0, g.r0), name="ystart", shape=TILE_XY.shape)
        y_end = stage.reg(Mux(g.r2 > cfg.height, cfg.height, g.r2), name="yend",
                          shape=TILE_XY.shape)
        y_switch = stage.reg(_clamp_row(cfg, g.r1), name="yswitch", shape=TILE_XY.shape)
        no_rows = (g.r0 >= g.r2) | (g.r0 >= cfg.height) | (g.r2 <= 0)
        empty = stage.reg(g.off_x | no_rows, name="empty")
    with stage.step("area"):
        area = p1 - p2
        return SimpleNamespace(
            **vars(tri), edges=edges, y_start=y_start, y_end=y_end, y_switch=y_switch,
            area=stage.reg(area, name="area", shape=signed(cfg.area_width)),
            narea=stage.reg(p2 - p1, name="narea", shape=signed(cfg.area_width)),
            empty=stage.reg(empty | (area == 0), name="empty"))


def _normalize(stage, cfg, tri):
    """Steps 6 and 7: the leading one of |area|; then |area| normalized to
    AREA_NORM_BITS bits (truncated), its shift and its sign."""
    mag_width = cfg.area_width - 1
    with stage.step("lead"):
        mag = Mux(tri.area < 0, tri.narea, tri.area)[:mag_width]
        msb = stage.reg(leading_one(mag), name="msb", shape=range(mag_width))
        mag = stage.reg(mag, name="mag")
        neg = stage.reg(tri.area < 0, name="neg")
    with stage.step("normalize"):
        top = mag_width - 1
        norm = (mag << (top - msb)[:unsigned_width(top)])[:mag_width]
        return SimpleNamespace(
            **vars(tri), area_n=stage.reg(norm[mag_width - cfg.AREA_NORM_BITS:], name="arean"),
            shift=stage.reg(msb - (cfg.AREA_NORM_BITS - 1), name="ashift", shape=signed(6)),
            neg=stage.reg(neg, name="neg"))


def _triangle_out(stage, tri):
    """The triangle at its last step (the triangle steps' latency), where
    the lanes are issued from; its valid bit and empty flag there and a
    step before, which the triangle steps' enable reads ahead."""
    names = ("geo", "vals", "y_start", "y_end", "y_switch", "area_n", "shift", "neg", "empty")
    out = stage.outputs({**{k: getattr(tri, k) for k in names},
                         **{f"edge{e}": v for e, v in enumerate(tri.edges)}})
    last = stage.latency
    return SimpleNamespace(
        **{k: out[k] for k in names}, edges=[out[f"edge{e}"] for e in range(3)],
        tag=stage.at(tri.tag, last, name="tag"),
        empty_before=stage.at(tri.empty, last - 1),
        valid=stage.at(tri.valid, last, name="valid", control=True),
        valid_before=stage.at(tri.valid, last - 1, name="valid", control=True))


# -- the lane issuer: RASTER_LANES lanes per triangle -------------------------

def _triangle_free(valid, empty, last_lane, held):
    """The triangle steps' enable: the last one is empty, or its triangle
    leaves (dropped, or its last lane issued)."""
    return ~valid | empty | (last_lane & ~held)


def _lane_counter(m, tri, t_adv, l_adv, platform):
    """The lane count of the triangle in the last triangle step, the skid
    register's flag, and the triangle steps' enable ``t_adv``.

    The lane stage's first registers have a skid register: a lane issues
    whenever none is held, so that the triangle steps' enable (and
    ``tri_in.ready``) depends on registers only, not on the lane steps',
    which the walker's record intake drives. ``t_adv``, read by some 2,500
    flip-flops and by the stream in front, is a register loaded with its
    value on the next state: as logic after ``held`` and the lane count,
    its net was on the path from them into the skid buffer before the
    rasterizer."""
    lane = Signal(range(RASTER_LANES), name="lane")
    held = Signal(name="issue_held")
    last_lane = lane == RASTER_LANES - 1
    issue = tri.valid & ~tri.empty & ~held
    lane_next = Mux(issue, Mux(last_lane, 0, lane + 1), lane)
    held_next = Mux(l_adv, 0, Mux(issue, 1, held))
    m.d.sync += [lane.eq(lane_next), held.eq(held_next)]
    load_ahead(m, t_adv, _triangle_free(Mux(t_adv, tri.valid_before, tri.valid),
                                        Mux(t_adv, tri.empty_before, tri.empty),
                                        lane_next == RASTER_LANES - 1, held_next),
               _triangle_free(tri.valid, tri.empty, last_lane, held), platform=platform)
    return SimpleNamespace(lane=lane, held=held, issue=issue)


def _issue_lanes(stage, cfg, lay, tri, issuer):
    """The lane steps' input (step 0, behind the skid register): the
    lane's number, its edge's operands (lanes 1..6), the triangle's own
    fields (lanes 0 and 7), and its channel's values and factors."""
    lane, g = issuer.lane, tri.geo

    def issued(layout, fields, *, name, control=False):
        return _skid_bundle(stage, issuer.held, layout, fields, name=f"issue_{name}",
                            control=control)

    # an edge on the divider: lanes 1..3 its step, lanes 4..6 its start
    edge_ops = [(g.x0, g.dx2, g.dy2), (g.x0, g.dx1, g.dy1), (g.x1, g.dx12, g.dy12)]
    edge_sel = Mux(lane >= 4, lane - 4, lane - 1)[:2]
    is_edge = (lane >= 1) & (lane <= 6)

    def by_edge(values):
        out = 0
        for k, v in enumerate(values):
            out = Mux(edge_sel == k, v, out)
        return Mux(is_edge, out, 0)

    channel, axis = lane[1:], lane[0]

    def by_channel(values):
        out = values[0]
        for k, v in enumerate(values[1:], 1):
            out = Mux(channel == k, v, out)
        return out

    return SimpleNamespace(
        lane=issued(Lane, {"valid": issuer.issue, "lane": lane}, name="lane", control=True),
        op=issued(lay.op, {
            "xt": by_edge([op[0] for op in edge_ops]), "dx": by_edge([op[1] for op in edge_ops]),
            "dy": by_edge([op[2] for op in edge_ops]), "vis": by_edge([e.vis for e in tri.edges]),
            "skip": by_edge([e.skip for e in tri.edges]),
            "t0": by_edge([e.t0 for e in tri.edges]),
            "multi": by_edge([e.multi for e in tri.edges]), "jump": lane >= 4,
            "area_n": tri.area_n,
        }, name="op"),
        # lanes 0 and 7 have no edge: their side fields carry the triangle's own
        tri0=issued(lay.tri0, {"ashift": tri.shift, "left_long": ~tri.neg, "tag": tri.tag},
                    name="tri0"),
        tri7=issued(lay.tri7, {"y_start": tri.y_start, "y_switch": tri.y_switch,
                               "y_end": tri.y_end}, name="tri7"),
        chan=issued(lay.chan, {
            "a": by_channel([tri.vals[c].as_value() for c in range(RASTER_CHANNELS)]),
            # x gradient: da1 dy2 - da2 dy1; y gradient: -(da1 dx2 - da2 dx1);
            # both negated for a negative area (|area| is divided)
            "u": Mux(axis, g.dx2, g.dy2), "v": Mux(axis, g.dx1, g.dy1), "axis": axis,
            "flip": tri.neg ^ axis,
            # the start value's factor: -x0 or y_start P - y0, and v1's and
            # v2's offsets from v0 on the lane's own axis
            "base": Mux(axis, (tri.y_start << cfg.subpixel_bits) - g.y0, -g.x0),
            "d1": Mux(axis, g.dy1, g.dx1), "d2": Mux(axis, g.dy2, g.dx2),
        }, name="chan"))


# -- the lane steps ------------------------------------------------------------

def _dy_term(cfg, xf, dy, width):
    """(2 xf - P) dy - 1 modulo 2^width, the start's term in dy, in logic:
    (xf dy) << 1, S partial products, plus -(dy << S) - 1 (with no subpixel
    bits, xf is 0 and the term is -dy - 1)."""
    bits = cfg.subpixel_bits
    # -(dy << S) - 1 in signed arithmetic (wider than ``width``), then cut
    terms = [(-1 - (dy << bits))[:width]]
    if bits:
        terms += [(t << 1)[:width] for t in mul_terms(xf, dy, width, a_signed=False)]
    return sum_mod(terms, width).as_signed()


def _lane_first(stage, cfg, lay, lanes):
    """Lane step 1: the start numerator's products, T dx (T = 2 P skip + T0,
    the first visible row's centre below the top vertex, doubled) and the
    term in dy; the channel's differences and the comparisons that find
    its smallest and largest vertex."""
    e, c = lanes.op, lanes.chan
    a0, a1, a2 = c.a[0], c.a[1], c.a[2]
    bits = cfg.subpixel_bits
    with stage.step("half"):
        return SimpleNamespace(
            op=_bundle(stage, lay.op1, {
                "dterm": _dy_term(cfg, e.xt[:bits], e.dy, lay.op1["dterm"].shape.width),
                "dx": e.dx, "dy": e.dy, "xi": e.xt[bits:].as_signed(), "vis": e.vis,
                "multi": e.multi, "jump": e.jump,
            }, name="op"),
            mprod=stage.product(Cat(e.t0, e.skip), e.dx, name="mprod"),
            chan=_bundle(stage, lay.chan1, {
                "a": c.a, "lt01": a0 < a1, "lt02": a0 < a2, "lt12": a1 < a2,
                "da1": a1 - a0, "da2": a2 - a0, "u": c.u, "v": c.v,
                "axis": c.axis, "flip": c.flip, **{k: c[k] for k in ANCHOR_FIELDS},
            }, name="chan"),
            lanes=lanes)


def _divider_operands(stage, cfg, lay, first):
    """Lane steps 2 and 3: the divider's dividend and divisor, and the
    gradient's numerator, registered.

    Step 2: the dividend dx (lanes 1..3; 0 for an edge of one row, never
    stepped, whose dx / dy could be beyond the divider's one correction),
    or m = floor((T dx + (2 xf - P) dy - 1) / 2P) (lanes 4..6; 0 for an
    edge with no visible row, whose skip may reach past it); lanes 0 and 7
    carry the triangle's own fields in its place. The numerator's
    products. Step 3: about 2^23 / area_n (lane 0, the reciprocal,
    ``cfg.recip_dividend``), |dx| / dy or |m| / dy (lanes 1..6); the
    numerator."""
    m, div, issued = stage.m, cfg.divider, first.lanes
    lane = issued.lane
    with stage.step("dividend"):
        side = Signal(lay.side, name=stage.full_name("side"), reset_less=True)
        tri0, tri7, number = stage[issued.tri0], stage[issued.tri7], stage.at(
            lane, name="lane", control=True).lane
        with m.If(stage.advance):
            with m.Switch(number):
                with m.Case(0):
                    m.d.sync += side.tri0.eq(tri0)
                with m.Case(RASTER_LANES - 1):
                    m.d.sync += side.tri7.eq(tri7)
                with m.Default():
                    o = first.op
                    start = (first.mprod + o.dterm) >> (cfg.subpixel_bits + 1)
                    per_row = Mux(o.multi, o.dx, 0)
                    m.d.sync += [side.edge.num.eq(Mux(o.jump, Mux(o.vis, start, 0), per_row)),
                                 side.edge.dy.eq(o.dy), side.edge.xi.eq(o.xi),
                                 side.edge.vis.eq(o.vis)]
        stage.made(side, tri0, tri7, number, first.op, first.mprod)
        pa = stage.product(first.chan.da1, first.chan.u, name="pa")
        pb = stage.product(first.chan.da2, first.chan.v, name="pb")
    with stage.step("operands"):
        num, first_lane = side.edge.num, stage.at(lane, name="lane", control=True).lane == 0
        return SimpleNamespace(
            side=side, lane=lane,
            div_a=stage.reg(Mux(first_lane, cfg.recip_dividend,
                                Mux(num < 0, -num, num)[:div.a_width]),
                            name="diva", shape=unsigned(div.a_width)),
            div_b=stage.reg(Mux(first_lane, stage.at(issued.op.area_n, name="arean"),
                                side.edge.dy),
                            name="divb", shape=unsigned(div.b_width)),
            numer=stage.reg(Mux(stage.at(first.chan.flip, name="flip"), pb - pa, pa - pb),
                            name="numer",
                            shape=signed(cfg.numer_width)))


def _channel_ends(stage, cfg, lay, first):
    """Lane step 2, for the start value: the channel's range end, the
    smallest vertex value (x lanes) or the largest (y lanes); and the
    plane's anchor, the midpoint of the edge between those two vertices:
    the sum of their values and the lane's factor of its gradient in twice
    the start value."""
    c = first.chan
    lts = (c.lt01, c.lt02, c.lt12)
    smallest, largest = extremes(*lts, [c.a[k] for k in range(3)])
    d_low, d_high = extremes(*lts, [0, c.d1, c.d2])
    with stage.step("ends", at=stage.step_of(c) + 1):
        return _bundle(stage, lay.keep, {
            "asum": smallest + largest, "ext": Mux(c.axis, largest, smallest), "axis": c.axis,
            "factor": anchor_factor(c.base, d_low, d_high, cfg.subpixel_one,
                                    cfg.start_factor_width),
        }, name="keep")


def _edge_result(stage, cfg, quot, ops):
    """The edge lanes' steps after the divider's (S): the quotient
    rounded to an integer, signed, corrected to the exact floor with its
    remainder (the correction's product, the remainder, the correction),
    then the edge's step (lanes 1..3) or start (lanes 4..6) at S + 5."""
    m, side = stage.m, ops.side
    qf, x_width = cfg.RECIP_QUOT_FRAC, cfg.edge_x.width
    with stage.scope("edge", start=quot):
        with stage.step("round"):
            rounded = ((quot + (1 << (qf - 1))) >> qf)[:x_width - 1]
            approx = stage.reg(Mux(stage[side].edge.num < 0, -rounded, rounded), name="approx",
                               shape=signed(x_width))
        with stage.step("product"):
            qprod = stage.product(approx, stage[side].edge.dy, name="qprod")
            approx = stage.reg(approx, name="approx")
        with stage.step("remainder"):
            # the quotient is within one of the floor: -dy <= rem < 2 dy
            rem = stage.reg(stage[side].edge.num - qprod, name="rem",
                            shape=signed(cfg.edge_term.width + 2))
            approx = stage.reg(approx, name="approx")
        with stage.step("correct"):
            qq, rr = _fix(approx, rem, stage[side].edge.dy)
            quot = stage.reg(qq, name="quot", shape=signed(x_width))
            rem = stage.reg(rr, name="rem", shape=cfg.edge_term.shape)
        with stage.step("result"):
            ed = stage[side].edge
            number = stage.at(ops.lane, name="lane", control=True).lane
            result = Signal(_layouts(cfg).result, name=stage.full_name("edge"), reset_less=True)
            with m.If(stage.advance):
                with m.If(~ed.vis):
                    m.d.sync += result.eq(0)
                with m.Elif(number >= 4):
                    m.d.sync += [result.start.x.eq(ed.xi + quot + 1),
                                 result.start.err.eq(ed.dy - 1 - rem)]
                with m.Else():
                    m.d.sync += [result.step.step.eq(quot), result.step.inc.eq(rem),
                                 result.step.den.eq(ed.dy)]
            return stage.made(result, ed, number, quot, rem)


def _gradient(stage, cfg, quot, ops):
    """The channel lanes' steps after the divider's (S): the gradient per
    pixel, modulo 2^(K + 1 + subpixel_bits), at S + 4: the numerator times
    lane 0's reciprocal, in two halves of the numerator (two 18 x 18
    multipliers), times P (a numerator is per vertex unit), rounded and
    shifted.

    The reciprocal and its shift are caught from lane 0 at S + 1 and held
    for the lanes behind it: registers loaded under a lane's condition, not
    on the steps (a quotient of 2^18 or more is halved, with one more
    shift)."""
    m = stage.m
    recip = Signal(cfg.RECIP_WIDTH, name="grad_recip", reset_less=True)
    gshift = Signal(range(cfg.grad_shift_min, cfg.grad_shift_max + 1), name="grad_gshift",
                    reset_less=True)
    over = quot[cfg.RECIP_WIDTH]
    with stage.scope("grad", start=quot):
        lane = stage.at(ops.lane, name="lane", control=True)
        with m.If(stage.advance & lane.valid & (lane.lane == 0)):
            m.d.sync += [
                recip.eq(Mux(over, quot[1:cfg.RECIP_WIDTH + 1], quot[:cfg.RECIP_WIDTH])),
                gshift.eq(cfg.grad_shift_base + stage[ops.side].tri0.ashift - over),
            ]
        with stage.step("numer"):
            numer = stage.reg(stage[ops.numer], name="numer")
        with stage.step("product"):
            split = (cfg.numer_width + 1) // 2
            plo = stage.product(numer[:split], recip, name="plo")
            phi = stage.product(numer[split:].as_signed(), recip, name="phi")
            shift = stage.reg(gshift, name="gshift")
            # the rounding constant of the shift, decoded a step early:
            # after gshift's decoder, the 3-input sum of the next step was
            # a critical path
            half = stage.reg(Const(1) << (gshift - 1)[:unsigned_width(cfg.grad_shift_max)],
                             name="half")
        with stage.step("round"):
            bits = cfg.subpixel_bits
            rounded = stage.reg((phi << (split + bits)) + (plo << bits) + half, name="round")
            shift = stage.reg(shift, name="gshift")
        with stage.step("shift"):
            return stage.reg((rounded >> shift)[:cfg.interp.width + 1 + bits], name="grad")


def _start_value(stage, cfg, grad, keep):
    """The lane's share of 2P times the start value, modulo 2^(K + 1 + S),
    three steps after its gradient's: x lanes (a_lo + a_hi) << (frac + S) +
    fx Gx; y lanes fy Gy (their sum, floored by 2P, is the value at column
    0 of the first visible row, see :func:`hshade.model.setup.start_value`)."""
    bits = cfg.subpixel_bits
    with stage.scope("start", start=grad):
        keep = stage[keep]
        base = Mux(keep.axis, 0, keep.asum << (cfg.attr_frac + bits))
        return start_share(stage, keep.factor, grad, base, cfg.interp.width + 1 + bits)


# -- the record --------------------------------------------------------------

def _gather(m, cfg, rec_out, l_adv, lanes, ready_next, platform):
    """The lanes gathered into the record register, lane by lane, and the
    lanes' enable ``l_adv``: they advance only when the record register is
    free or being taken, so a waiting record never changes."""
    k_width, low = cfg.interp.width, cfg.subpixel_bits + 1
    rec = field_registers(m, rec_out.payload, name="rec")
    # the low bits of each x lane's share: the start is the two shares'
    # sum floored by 2P
    share_low = Signal(ArrayLayout(low, RASTER_CHANNELS), name="rec_sharelow", reset_less=True)
    lane, side, keep = lanes.lane, lanes.side, lanes.keep
    grad, share, eres = lanes.grad, lanes.share, lanes.edge
    arrive = l_adv & lane.valid
    ln = lane.lane
    with m.If(arrive):
        for c in range(RASTER_CHANNELS):
            ch = rec.chan[c]
            with m.If(ln == 2 * c):
                m.d.sync += [ch.dx.eq(grad[:k_width]), ch.start.eq(share[low:]),
                             ch.lo.eq(keep.ext), share_low[c].eq(share[:low])]
            with m.If(ln == 2 * c + 1):
                carry = (share_low[c] + share[:low]) >> low
                m.d.sync += [ch.dy.eq(grad[:k_width]), ch.hi.eq(keep.ext),
                             ch.start.eq(ch.start + share[low:] + carry)]
        for k in range(3):
            with m.If(ln == 1 + k):
                m.d.sync += [rec.edge[k].step.eq(eres.step.step),
                             rec.edge[k].inc.eq(eres.step.inc),
                             rec.edge[k].den.eq(eres.step.den)]
            with m.If(ln == 4 + k):
                m.d.sync += [rec.edge[k].x.eq(eres.start.x), rec.edge[k].err.eq(eres.start.err)]
        with m.If(ln == 0):
            m.d.sync += [rec.tag.eq(side.tri0.tag), rec.left_long.eq(side.tri0.left_long)]

    done = arrive & (ln == RASTER_LANES - 1)
    free = can_take(rec_out)
    if ready_next is None:
        m.d.comb += l_adv.eq(free)
    else:
        valid_next = done | (rec_out.valid & ~rec_out.ready)
        load_ahead(m, l_adv, ~valid_next | ready_next, free, platform=platform)
    with m.If(done):
        m.d.sync += [rec_out.valid.eq(1), rec.y_start.eq(side.tri7.y_start),
                     rec.y_switch.eq(side.tri7.y_switch), rec.y_end.eq(side.tri7.y_end)]
    with m.Elif(rec_out.ready):
        m.d.sync += rec_out.valid.eq(0)


def _busy(m, tri_in, rec_out, tri, depth):
    """Triangles in flight (at most ``depth``): taken, and not yet dropped
    (an empty one leaves the last triangle step at once) or delivered."""
    inflight = Signal(range(depth + 1), name="inflight")
    came = tri_in.valid & tri_in.ready
    dropped = tri.valid & tri.empty
    delivered = rec_out.valid & rec_out.ready
    m.d.sync += inflight.eq(inflight + came - dropped - delivered)
    return inflight != 0
