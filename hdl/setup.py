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
"""

from functools import lru_cache
from types import SimpleNamespace

from amaranth.hdl import Module, Signal, Mux, Cat, Const, signed, unsigned
from amaranth.lib import data, wiring, stream
from amaranth.lib.data import StructLayout, ArrayLayout, UnionLayout
from amaranth.lib.wiring import In, Out

from ..formats import (RasterConfig, SCREEN, SCREEN_DEPTH, ATTR, EDGE_X, EDGE_TERM, EDGE_STEP,
                       RASTER_ATTRS, RASTER_CHANNELS, RASTER_LANES, unsigned_width)
from .arith import groups, leading_one, mul_terms, sum_mod
from .divider import DIVIDER_LATENCY, divider_datapath
from .pipeline import Stage, can_take, field_registers, load_ahead


__all__ = ["VERTEX", "EDGE", "triangle_layout", "channel_layout", "record_layout",
           "TRIANGLE_STAGES", "LANE_STAGES", "SETUP_LATENCY", "setup_logic", "TriangleSetup"]

#: A vertex of the triangle stream.
VERTEX = StructLayout({"x": SCREEN.shape, "y": SCREEN.shape, "z": SCREEN_DEPTH.shape,
                       "attr": ArrayLayout(ATTR.shape, RASTER_ATTRS)})
#: An edge's DDA state (see :class:`hshade.model.setup.Edge`).
EDGE = StructLayout({"x": EDGE_X.shape, "err": EDGE_TERM.shape, "step": EDGE_STEP.shape,
                     "inc": EDGE_TERM.shape, "den": EDGE_TERM.shape})

#: Triangle pipeline: compare; sort; differences; products; area; leading
#: one; normalize.
TRIANGLE_STAGES = 7
#: Lane pipeline after its first register: three steps of the divider's
#: operands (m, the channel's differences, the operands registered), the
#: divider (the numerators alongside); then the rounded quotient; the correction's product and the
#: gradient's; the remainder and the rounding; the correction and the
#: gradient; three steps of the start value's product and sum (the edge's
#: result in the first).
LANE_STAGES = 3 + DIVIDER_LATENCY + 7
#: Cycles from a triangle taken to its record valid, with no stall: the
#: triangle pipeline, the lanes (the last issued seven cycles after the
#: first), the record register.
SETUP_LATENCY = TRIANGLE_STAGES + 1 + LANE_STAGES + (RASTER_LANES - 1) + 1


def triangle_layout(cfg):
    return StructLayout({"v": ArrayLayout(VERTEX, 3), "tag": unsigned(cfg.tag_width)})


def channel_layout(cfg):
    k = cfg.interp.width
    return StructLayout({"start": unsigned(k), "dx": unsigned(k), "dy": unsigned(k),
                         "lo": signed(cfg.channel_width), "hi": signed(cfg.channel_width)})


def record_layout(cfg):
    row = unsigned(cfg.row_width)
    return StructLayout({
        "y_start": row, "y_switch": row, "y_end": row, "left_long": 1,
        "edge": ArrayLayout(EDGE, 3),
        "chan": ArrayLayout(channel_layout(cfg), RASTER_CHANNELS),
        "tag": unsigned(cfg.tag_width),
    })


# -- the set-up's register bundles, in one place ---------------------------------

class Lane(data.Struct):
    """A lane's number, and whether the step holds one."""
    valid: 1
    lane: range(RASTER_LANES)


class EdgeVisibility(data.Struct):
    """An edge has a visible row; the rows it skips above the viewport."""
    vis: 1
    skip: unsigned(SCREEN.width)


class EdgeSide(data.Struct):
    """An edge lane's fields beside the divider: the dividend (signed), dy,
    the edge's top x, its visibility and dx - dy's parity."""
    num: signed(26)
    dy: unsigned(SCREEN.width)
    xt: SCREEN.shape
    vis: 1
    even: 1


class EdgeStep(data.Struct):
    """An edge's per-row step (lanes 1..3)."""
    step: EDGE_STEP.shape
    inc: EDGE_TERM.shape
    den: EDGE_TERM.shape


class EdgeStart(data.Struct):
    """An edge's state at its first visible row (lanes 4..6)."""
    x: EDGE_X.shape
    err: EDGE_TERM.shape


class EdgeResult(data.Union):
    """An edge lane's result: its step or its start."""
    step: EdgeStep
    start: EdgeStart


#: The start value's factor in a channel lane: -x0 or y_start - y0, and
#: v1's and v2's offsets from v0 on the lane's axis.
ANCHOR_FIELDS = ("base", "d1", "d2")


@lru_cache(maxsize=None)
def _layouts(cfg):
    """The bundles whose widths follow the configuration."""
    delta = signed(cfg.delta_width)
    chan_s = signed(cfg.channel_width)
    row = unsigned(cfg.row_width)
    screen_u = unsigned(SCREEN.width)
    anchor = dict(zip(ANCHOR_FIELDS, (signed(SCREEN.width + 1), delta, delta)))
    tri0 = StructLayout({"ashift": signed(6), "left_long": 1, "tag": unsigned(cfg.tag_width)})
    tri7 = StructLayout({"y_start": row, "y_switch": row, "y_end": row})
    return SimpleNamespace(
        # triangle step 2: the sorted vertices' geometry, and channel values
        geo=StructLayout({
            **{k: SCREEN.shape for k in ("x0", "y0", "x1", "y1", "y2")},
            **{k: delta for k in ("dx1", "dy1", "dx2", "dy2", "dx12", "dy12")},
            "y_start": signed(SCREEN.width), "y_end": signed(SCREEN.width), "off_x": 1}),
        vals=ArrayLayout(ArrayLayout(chan_s, 3), RASTER_CHANNELS),
        # lane step 0: the edge's operands; lanes 0 and 7's triangle fields; the channel
        op=StructLayout({"xt": SCREEN.shape, "dx": delta, "dy": screen_u, "vis": 1,
                         "skip": screen_u, "jump": 1, "area_n": unsigned(cfg.AREA_NORM_BITS)}),
        tri0=tri0, tri7=tri7,
        chan=StructLayout({"a": ArrayLayout(chan_s, 3), "u": delta, "v": delta, "axis": 1,
                           "flip": 1, **anchor}),
        # lane step 1
        op1=StructLayout({"half": signed(SCREEN.width + 2), "dx": delta, "dy": screen_u,
                          "xt": SCREEN.shape, "vis": 1, "even": 1, "jump": 1}),
        chan1=StructLayout({"a": ArrayLayout(chan_s, 3), "lt01": 1, "lt02": 1, "lt12": 1,
                            "da1": signed(cfg.channel_delta_width),
                            "da2": signed(cfg.channel_delta_width),
                            "u": delta, "v": delta, "axis": 1, "flip": 1, **anchor}),
        # lane step 2 on: an edge lane's or lanes 0 and 7's side fields; the
        # channel's values kept for the start value
        side=UnionLayout({"edge": EdgeSide, "tri0": tri0, "tri7": tri7}),
        keep=StructLayout({"asum": signed(cfg.channel_width + 1), "ext": chan_s, "axis": 1,
                           "factor": signed(cfg.start_factor_width)}),
    )


def _carry(stage, view, cycles, *, name, control=False):
    """A struct view delayed by ``cycles`` steps, still a view."""
    return view.shape()(stage.delay(view.as_value(), cycles, name=name, control=control))


def _carry_lane(stage, lane, side, keep, cycles, *, step):
    """A lane's views ``cycles`` steps on: its lane (a valid bit, so reset),
    side and keep."""
    return (_carry(stage, lane, cycles, name=f"{step}_lane", control=True),
            _carry(stage, side, cycles, name=f"{step}_side"),
            _carry(stage, keep, cycles, name=f"{step}_keep"))


def _bundle(stage, layout, fields, *, name, control=False):
    """Register ``fields`` (a dict) as one struct of ``layout`` (data unless
    ``control``, see :class:`~hshade.hdl.pipeline.Stage`)."""
    sig = Signal(layout, name=name, reset_less=not control)
    with stage.m.If(stage.advance):
        stage.m.d.sync += [sig[k].eq(v) for k, v in fields.items()]
    return sig


def _skid_bundle(stage, held, layout, fields, *, name, control=False):
    """Like :func:`_bundle`, for a stage's first register fed through a
    skid register (``held``, set and cleared by the caller): when the stage
    advances it loads the waiting copy if one is held, else ``fields``; when
    it does not and nothing is held, ``fields`` are parked in the copy."""
    m = stage.m
    sig = Signal(layout, name=name, reset_less=not control)
    copy = Signal(layout, name=f"{name}_skid", reset_less=True)
    fresh = Signal(layout, name=f"{name}_in")
    m.d.comb += [fresh[k].eq(v) for k, v in fields.items()]
    with m.If(stage.advance):
        m.d.sync += sig.eq(Mux(held, copy.as_value(), fresh.as_value()))
    with m.Elif(~held):
        m.d.sync += copy.eq(fresh)
    return sig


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


def anchor_factor(base, d_low, d_high, width):
    """A lane's factor of its gradient in twice the start value: twice the
    distance along the lane's axis from the channel's anchor (the midpoint
    of the edge between its smallest and largest vertices) to the centre
    of column 0 (x lanes) or of row y_start (y lanes), 2 base + 1 - d_low -
    d_high, with ``base`` -x0 or y_start - y0 and ``d_*`` the two vertices'
    offsets from v0 on the axis (0 for v0 itself). Its value fits
    ``width`` signed bits, so it is computed modulo 2^width."""
    return ((base << 1) + 1 - d_low - d_high)[:width].as_signed()


def start_share(stage, factor, grad, base, width):
    """A lane's share of twice the start value, modulo 2^width, three steps
    on: base + factor * grad, the product in logic (shift and add, no DSP
    block): partial products in runs of four, their pairs, their sum."""
    terms = mul_terms(factor, grad, width, a_signed=True)
    parts = [stage.reg(sum_mod(grp, width), name=f"s5_part{k}")
             for k, grp in enumerate(groups(terms, 4))]
    base = stage.reg(base, name="s5_base", shape=unsigned(width))
    pairs = [stage.reg(sum_mod(grp, width), name=f"s6_pair{k}")
             for k, grp in enumerate(groups(parts, 2))]
    base = stage.reg(base, name="s6_base")
    return stage.reg(sum_mod([base] + pairs, width), name="s7_share")


class TriangleSetup(wiring.Component):
    """Triangle set-up for the scanline rasterizer: a triangle in, its
    record out (none for a triangle with no pixel to walk).

    Parameters (keyword-only; see :class:`hshade.formats.RasterConfig`)
    ----------
    width, height : the viewport
    tag_width : bits of the triangle's tag
    attr_frac : fractional bits of the interpolators
    table_size, log_frac, mant_frac : the divider's precision

    Members
    -------
    i : In(stream.Signature(triangle_layout(cfg)))
        Three vertices (x, y, z, attr[3]) and a tag.
    o : Out(stream.Signature(record_layout(cfg)))
        The record, as :func:`hshade.model.setup.setup` computes it.
    busy : Out(1)
        A triangle is in the set-up.
    """
    def __init__(self, cfg=None, **params):
        self.cfg = cfg = RasterConfig(**params) if cfg is None else cfg
        super().__init__({
            "i": In(stream.Signature(triangle_layout(cfg))),
            "o": Out(stream.Signature(record_layout(cfg))),
            "busy": Out(1),
        })

    #: A triangle is taken every RASTER_LANES cycles at most.
    initiation_interval = RASTER_LANES

    #: Cycles from a triangle taken to its record valid, with no stall.
    latency = SETUP_LATENCY

    def elaborate(self, platform):
        m = Module()
        m.d.comb += self.busy.eq(setup_logic(m, self.cfg, self.i, self.o, platform=platform))
        return m


def setup_logic(m, cfg, tri_in, rec_out, *, platform=None, ready_next=None, probes=None):
    """Build the set-up into module ``m`` between streams ``tri_in``
    (triangles) and ``rec_out`` (records); returns its busy signal. (A
    function, so that the rasterizer holds the set-up and the walker in one
    Verilog module.)

    ``ready_next``, if given, is ``rec_out.ready`` on the next cycle, as a
    function of this cycle's state (the walker's record buffer can tell):
    the lanes' enable, which some 3,000 flip-flops read, is then a register
    loaded with its next value instead of logic after ``rec_out.ready``.
    The triangle steps' enable (``tri_in.ready``) is always such a
    register. With a dict ``probes``, ``probes["tri_adv"]`` (and, with
    ``ready_next``, ``probes["lane_adv"]``) is each enable and the value
    it must have, for tests (:func:`~hshade.hdl.pipeline.load_ahead`)."""
    lay = _layouts(cfg)
    t_adv, l_adv = Signal(init=1, name="tri_adv"), Signal(init=1, name="lane_adv")
    tstage, lstage = Stage(m, t_adv, platform=platform), Stage(m, l_adv, platform=platform)

    tri = _sort(tstage, tri_in)
    tri = _differences(tstage, cfg, lay, tri)
    tri = _area(tstage, cfg, tri)
    tri = _normalize(tstage, cfg, tri)

    issuer = _lane_counter(m, tri, t_adv, l_adv, probes)
    m.d.comb += tri_in.ready.eq(t_adv)
    lanes = _issue_lanes(lstage, cfg, lay, tri, issuer)
    first = _lane_first(lstage, cfg, lay, lanes)
    ops = _divider_operands(lstage, cfg, lay, first)
    keep = _channel_ends(lstage, cfg, lay, first)
    quot, _ = divider_datapath(cfg.divider, lstage, ops.div_a, ops.div_b, name="div")
    after = _after_divider(lstage, ops, keep)

    edge = _edge_result(lstage, cfg, quot, after)
    grad = _gradient(lstage, cfg, quot, ops.numer, after)
    share = _start_value(lstage, cfg, grad, after[4].keep)
    gathered = SimpleNamespace(**vars(after[7]), grad=lstage.delay(grad, 3, name="s7_grad"),
                               share=share, edge=_carry(lstage, edge, 2, name="s7_edge"))
    _gather(m, cfg, rec_out, l_adv, gathered, ready_next, probes)
    return _busy(m, tri_in, rec_out, tri)


# -- the triangle steps --------------------------------------------------------

def _carry_views(stage, n, views):
    """``views`` one step on, as step ``n``'s (named ``t{n}_{k}``)."""
    return [_carry(stage, v, 1, name=f"t{n}_{k}") for k, v in enumerate(views)]


def _carry_triangle(stage, n, tri, **made):
    """The triangle's fields that wait for the lanes (its geometry, channel
    values, edges, switch row, tag and valid bit) one step on, as step
    ``n``'s, with the values ``made`` in that step."""
    geo, vals, *edges = _carry_views(stage, n, [tri.geo, tri.vals] + tri.edges)
    return SimpleNamespace(
        geo=geo, vals=vals, edges=edges,
        y_switch=stage.reg(tri.y_switch, name=f"t{n}_yswitch"),
        tag=stage.reg(tri.tag, name=f"t{n}_tag"),
        valid=stage.reg(tri.valid, name=f"t{n}_valid", control=True), **made)


def _sort(stage, tri_in):
    """Steps 0 and 1: the order of the vertices' y (ties by input
    position), then the vertices sorted by it."""
    tri = tri_in.payload
    verts = [tri.v[k] for k in range(3)]
    raw = [stage.reg(v.as_value(), name=f"t0_v{k}") for k, v in enumerate(verts)]
    before = {(j, k): stage.reg(verts[j].y <= verts[k].y, name=f"t0_before{j}{k}")
              for j in range(3) for k in range(j + 1, 3)}
    tag = stage.reg(tri.tag, name="t0_tag")
    valid = stage.reg(tri_in.valid, name="t0_valid", control=True)

    def is_before(j, k):
        return before[(j, k)] if j < k else ~before[(k, j)]
    ranks = [sum(is_before(j, k) for j in range(3) if j != k) for k in range(3)]
    srt = [stage.reg(Mux(ranks[0] == k, raw[0], Mux(ranks[1] == k, raw[1], raw[2])),
                     name=f"t1_v{k}", shape=VERTEX) for k in range(3)]
    return SimpleNamespace(v=srt, tag=stage.reg(tag, name="t1_tag"),
                           valid=stage.reg(valid, name="t1_valid", control=True))


def _differences(stage, cfg, lay, tri):
    """Step 2: the differences, rows and bounding box of the sorted
    vertices; each vertex's channel values (depth, widened to signed, then
    the attributes)."""
    v0, v1, v2 = tri.v
    x0, y0, x1, y1, x2, y2 = v0.x, v0.y, v1.x, v1.y, v2.x, v2.y
    geo = _bundle(stage, lay.geo, {
        "x0": x0, "y0": y0, "x1": x1, "y1": y1, "y2": y2,
        "dx1": x1 - x0, "dy1": y1 - y0, "dx2": x2 - x0, "dy2": y2 - y0,
        "dx12": x2 - x1, "dy12": y2 - y1,
        "y_start": Mux(y0 < 0, 0, y0), "y_end": Mux(y2 > cfg.height, cfg.height, y2),
        # the bounding box misses the viewport's pixel centres
        "off_x": ((x0 <= 0) & (x1 <= 0) & (x2 <= 0))
                 | ((x0 >= cfg.width) & (x1 >= cfg.width) & (x2 >= cfg.width)),
    }, name="t2_geo")
    vals = Signal(lay.vals, name="t2_vals", reset_less=True)
    with stage.m.If(stage.advance):
        for k, v in enumerate(tri.v):
            stage.m.d.sync += vals[0][k].eq(Cat(v.z, Const(0, 1)).as_signed())
            stage.m.d.sync += [vals[1 + a][k].eq(v.attr[a]) for a in range(RASTER_ATTRS)]
    return SimpleNamespace(geo=geo, vals=vals, tag=stage.reg(tri.tag, name="t2_tag"),
                           valid=stage.reg(tri.valid, name="t2_valid", control=True))


def _area(stage, cfg, tri):
    """Steps 3 and 4: the area's products, the switch row, the edges'
    visibility and the rows they skip above the viewport; then the area,
    its negation (for its magnitude a step later) and the empty flag."""
    g = tri.geo
    edges = []
    for e, (yt, yb) in enumerate([(g.y0, g.y2), (g.y0, g.y1), (g.y1, g.y2)]):
        # a visible row: max(yt, 0) < min(yb, height), as compares side by side
        edges.append(_bundle(stage, EdgeVisibility, {
            "vis": (yt < yb) & (yb > 0) & (yt < cfg.height),
            "skip": Mux(yt < 0, -yt, 0),
        }, name=f"t3_edge{e}"))
    p1 = stage.product(g.dx1, g.dy2, name="t3_p1")
    p2 = stage.product(g.dx2, g.dy1, name="t3_p2")
    y_sw = Mux(g.y1 < g.y_start, g.y_start, Mux(g.y1 > g.y_end, g.y_end, g.y1))
    empty = stage.reg(g.off_x | (g.y_start >= g.y_end), name="t3_empty")
    geo, vals = _carry_views(stage, 3, [g, tri.vals])
    tri = SimpleNamespace(geo=geo, vals=vals, edges=edges,
                          y_switch=stage.reg(y_sw, name="t3_yswitch", shape=signed(SCREEN.width)),
                          tag=stage.reg(tri.tag, name="t3_tag"),
                          valid=stage.reg(tri.valid, name="t3_valid", control=True))

    area = p1 - p2
    return _carry_triangle(
        stage, 4, tri,
        area=stage.reg(area, name="t4_area", shape=signed(cfg.area_width)),
        narea=stage.reg(p2 - p1, name="t4_narea", shape=signed(cfg.area_width)),
        empty=stage.reg(empty | (area == 0), name="t4_empty"))


def _normalize(stage, cfg, tri):
    """Steps 5 and 6: the leading one of |area|; then |area| normalized to
    AREA_NORM_BITS bits (truncated), its shift and its sign. Keeps step 5's
    valid and empty bits, which the triangle steps' enable reads ahead."""
    mag_width = cfg.area_width - 1
    mag = Mux(tri.area < 0, tri.narea, tri.area)[:mag_width]
    t5 = _carry_triangle(
        stage, 5, tri,
        msb=stage.reg(leading_one(mag), name="t5_msb", shape=range(mag_width)),
        mag=stage.reg(mag, name="t5_mag"),
        neg=stage.reg(tri.area < 0, name="t5_neg"),
        empty=stage.reg(tri.empty, name="t5_empty"))

    top = mag_width - 1
    norm = (t5.mag << (top - t5.msb)[:unsigned_width(top)])[:mag_width]
    return _carry_triangle(
        stage, 6, t5,
        area_n=stage.reg(norm[mag_width - cfg.AREA_NORM_BITS:], name="t6_arean"),
        shift=stage.reg(t5.msb - (cfg.AREA_NORM_BITS - 1), name="t6_ashift", shape=signed(6)),
        neg=stage.reg(t5.neg, name="t6_neg"),
        empty=stage.reg(t5.empty, name="t6_empty"),
        valid5=t5.valid, empty5=t5.empty)


# -- the lane issuer: RASTER_LANES lanes per triangle -------------------------

def _triangle_free(valid6, empty6, last_lane, held):
    """The triangle steps' enable: the last one is empty, or its triangle
    leaves (dropped, or its last lane issued)."""
    return ~valid6 | empty6 | (last_lane & ~held)


def _lane_counter(m, tri, t_adv, l_adv, probes):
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
    held = Signal(name="l0_held")
    last_lane = lane == RASTER_LANES - 1
    issue = tri.valid & ~tri.empty & ~held
    lane_next = Mux(issue, Mux(last_lane, 0, lane + 1), lane)
    held_next = Mux(l_adv, 0, Mux(issue, 1, held))
    m.d.sync += [lane.eq(lane_next), held.eq(held_next)]
    load_ahead(m, t_adv, _triangle_free(Mux(t_adv, tri.valid5, tri.valid),
                                        Mux(t_adv, tri.empty5, tri.empty),
                                        lane_next == RASTER_LANES - 1, held_next),
               _triangle_free(tri.valid, tri.empty, last_lane, held), probes=probes)
    return SimpleNamespace(lane=lane, held=held, issue=issue)


def _issue_lanes(stage, cfg, lay, tri, issuer):
    """The lane stage's first registers (behind the skid register): the
    lane's number, its edge's operands (lanes 1..6), the triangle's own
    fields (lanes 0 and 7), and its channel's values and factors."""
    lane, g = issuer.lane, tri.geo

    def issued(layout, fields, *, name, control=False):
        return _skid_bundle(stage, issuer.held, layout, fields, name=name, control=control)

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
        lane=issued(Lane, {"valid": issuer.issue, "lane": lane}, name="l0_lane", control=True),
        op=issued(lay.op, {
            "xt": by_edge([op[0] for op in edge_ops]), "dx": by_edge([op[1] for op in edge_ops]),
            "dy": by_edge([op[2] for op in edge_ops]), "vis": by_edge([e.vis for e in tri.edges]),
            "skip": by_edge([e.skip for e in tri.edges]), "jump": lane >= 4,
            "area_n": tri.area_n,
        }, name="l0_op"),
        # lanes 0 and 7 have no edge: their side fields carry the triangle's own
        tri0=issued(lay.tri0, {"ashift": tri.shift, "left_long": ~tri.neg, "tag": tri.tag},
                    name="l0_tri0"),
        tri7=issued(lay.tri7, {"y_start": g.y_start, "y_switch": tri.y_switch,
                               "y_end": g.y_end}, name="l0_tri7"),
        chan=issued(lay.chan, {
            "a": by_channel([tri.vals[c].as_value() for c in range(RASTER_CHANNELS)]),
            # x gradient: da1 dy2 - da2 dy1; y gradient: -(da1 dx2 - da2 dx1);
            # both negated for a negative area (|area| is divided)
            "u": Mux(axis, g.dx2, g.dy2), "v": Mux(axis, g.dx1, g.dy1), "axis": axis,
            "flip": tri.neg ^ axis,
            # the start value's factor: -x0 or y_start - y0, and v1's and
            # v2's offsets from v0 on the lane's own axis
            "base": Mux(axis, g.y_start - g.y0, -g.x0),
            "d1": Mux(axis, g.dy1, g.dx1), "d2": Mux(axis, g.dy2, g.dx2),
        }, name="l0_chan"))


# -- the lane steps ------------------------------------------------------------

def _lane_first(stage, cfg, lay, lanes):
    """Lane step 1: m's product and half-term; the channel's differences
    and the comparisons that find its smallest and largest vertex."""
    e, c = lanes.op, lanes.chan
    a0, a1, a2 = c.a[0], c.a[1], c.a[2]
    return SimpleNamespace(
        op=_bundle(stage, lay.op1, {
            "half": (e.dx - e.dy - 1) >> 1, "dx": e.dx, "dy": e.dy,
            "xt": e.xt, "vis": e.vis, "even": ~(e.dx - e.dy)[0], "jump": e.jump,
        }, name="l1_op"),
        mprod=stage.product(e.skip, e.dx, name="l1_mprod"),
        tri0=_carry(stage, lanes.tri0, 1, name="l1_tri0"),
        tri7=_carry(stage, lanes.tri7, 1, name="l1_tri7"),
        area_n=stage.reg(e.area_n, name="l1_arean"),
        chan=_bundle(stage, lay.chan1, {
            "a": c.a, "lt01": a0 < a1, "lt02": a0 < a2, "lt12": a1 < a2,
            "da1": a1 - a0, "da2": a2 - a0, "u": c.u, "v": c.v,
            "axis": c.axis, "flip": c.flip, **{k: c[k] for k in ANCHOR_FIELDS},
        }, name="l1_chan"),
        lane=_carry(stage, lanes.lane, 1, name="l1_lane", control=True))


def _divider_operands(stage, cfg, lay, first):
    """Lane steps 2 and 3: the divider's dividend and divisor, and the
    gradient's numerator, registered.

    Step 2: the dividend dx (lanes 1..3), or m = skip dx + floor((dx - dy
    - 1) / 2) (lanes 4..6; 0 for an edge with no visible row, whose skip
    may reach past it); lanes 0 and 7 carry the triangle's own fields in
    its place. The numerator's products. Step 3: about 2^23 / area_n (lane
    0, the reciprocal, ``cfg.recip_dividend``), |dx| / dy or |m| / dy
    (lanes 1..6); the numerator."""
    m, div = stage.m, cfg.divider
    side = Signal(lay.side, name="l2_side", reset_less=True)
    with m.If(stage.advance):
        with m.Switch(first.lane.lane):
            with m.Case(0):
                m.d.sync += side.tri0.eq(first.tri0)
            with m.Case(RASTER_LANES - 1):
                m.d.sync += side.tri7.eq(first.tri7)
            with m.Default():
                o = first.op
                m.d.sync += [side.edge.num.eq(Mux(o.jump, Mux(o.vis, first.mprod + o.half, 0),
                                                  o.dx)),
                             side.edge.dy.eq(o.dy), side.edge.xt.eq(o.xt),
                             side.edge.vis.eq(o.vis), side.edge.even.eq(o.even)]
    area_n = stage.reg(first.area_n, name="l2_arean")
    pa = stage.product(first.chan.da1, first.chan.u, name="l2_pa")
    pb = stage.product(first.chan.da2, first.chan.v, name="l2_pb")
    flip = stage.reg(first.chan.flip, name="l2_flip")
    lane = _carry(stage, first.lane, 1, name="l2_lane", control=True)

    num = side.edge.num
    return SimpleNamespace(
        side=side, lane=lane,
        div_a=stage.reg(Mux(lane.lane == 0, cfg.recip_dividend,
                            Mux(num < 0, -num, num)[:div.a_width]),
                        name="l3_diva", shape=unsigned(div.a_width)),
        div_b=stage.reg(Mux(lane.lane == 0, area_n, side.edge.dy), name="l3_divb",
                        shape=unsigned(div.b_width)),
        numer=stage.reg(Mux(flip, pb - pa, pa - pb), name="l3_numer",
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
    return _bundle(stage, lay.keep, {
        "asum": smallest + largest, "ext": Mux(c.axis, largest, smallest), "axis": c.axis,
        "factor": anchor_factor(c.base, d_low, d_high, cfg.start_factor_width),
    }, name="l2_keep")


def _after_divider(stage, ops, keep):
    """Each lane's number, side fields and kept channel values at the
    divider's output step S (``[0]``) and the steps after it (``[n]`` at S
    + n, for the n that read them)."""
    dl = DIVIDER_LATENCY
    at = {0: SimpleNamespace(lane=_carry(stage, ops.lane, dl + 1, name="l_lane", control=True),
                             side=_carry(stage, ops.side, dl + 1, name="l_side"),
                             keep=_carry(stage, keep, dl + 1, name="l_keep"))}
    for n, (prev, step) in {1: (0, 1), 2: (1, 1), 3: (2, 1), 4: (3, 1), 7: (4, 3)}.items():
        p = at[prev]
        lane, side, kept = _carry_lane(stage, p.lane, p.side, p.keep, step, step=f"s{n}")
        at[n] = SimpleNamespace(lane=lane, side=side, keep=kept)
    return at


def _edge_result(stage, cfg, quot, after):
    """Steps S + 1 to S + 5: the divider's quotient rounded to an integer,
    signed, corrected to the exact floor with its remainder (the
    correction's product, the remainder, the correction), then the edge's
    step (lanes 1..3) or start (lanes 4..6)."""
    m = stage.m
    qf = cfg.RECIP_QUOT_FRAC
    rounded = ((quot + (1 << (qf - 1))) >> qf)[:EDGE_X.width - 1]
    approx = stage.reg(Mux(after[0].side.edge.num < 0, -rounded, rounded), name="s1_approx",
                       shape=signed(EDGE_X.width))
    qprod = stage.product(approx, after[1].side.edge.dy, name="s2_qprod")
    approx = stage.reg(approx, name="s2_approx")
    rem = stage.reg(after[2].side.edge.num - qprod, name="s3_rem",
                    shape=signed(EDGE_X.width + 1))
    approx = stage.reg(approx, name="s3_approx")
    qq, rr = _fix(approx, rem, after[3].side.edge.dy)
    quot = stage.reg(qq, name="s4_quot", shape=signed(EDGE_X.width))
    rem = stage.reg(rr, name="s4_rem", shape=unsigned(SCREEN.width))

    ed = after[4].side.edge
    result = Signal(EdgeResult, name="s5_edge", reset_less=True)
    with m.If(stage.advance):
        with m.If(~ed.vis):
            m.d.sync += result.eq(0)
        with m.Elif(after[4].lane.lane >= 4):
            m.d.sync += [result.start.x.eq(ed.xt + quot + 1),
                         result.start.err.eq(((ed.dy - rem) << 1) - 1 - ed.even)]
        with m.Else():
            m.d.sync += [result.step.step.eq(quot), result.step.inc.eq(rem << 1),
                         result.step.den.eq(ed.dy << 1)]
    return result


def _gradient(stage, cfg, quot, numer, after):
    """Steps S + 1 to S + 4: the channel's gradient, modulo 2^(K + 1): the
    numerator times lane 0's reciprocal, caught at S + 1 for the lanes
    behind it (a quotient of 2^18 or more is halved, with one more shift),
    in two halves of the numerator (two 18 x 18 multipliers), rounded and
    shifted."""
    m = stage.m
    recip = Signal(cfg.RECIP_WIDTH, name="s1_recip", reset_less=True)
    gshift = Signal(range(cfg.grad_shift_min, cfg.grad_shift_max + 1), name="s1_gshift",
                    reset_less=True)
    over = quot[cfg.RECIP_WIDTH]
    lane = after[0].lane
    with m.If(stage.advance & lane.valid & (lane.lane == 0)):
        m.d.sync += [
            recip.eq(Mux(over, quot[1:cfg.RECIP_WIDTH + 1], quot[:cfg.RECIP_WIDTH])),
            gshift.eq(cfg.grad_shift_base + after[0].side.tri0.ashift - over),
        ]
    numer = stage.reg(stage.delay(numer, DIVIDER_LATENCY, name="l_numer"), name="s1_numer")

    split = (cfg.numer_width + 1) // 2
    plo = stage.product(numer[:split], recip, name="s2_plo")
    phi = stage.product(numer[split:].as_signed(), recip, name="s2_phi")
    gshift_s2 = stage.reg(gshift, name="s2_gshift")
    # the rounding constant of the shift, decoded a step early: after
    # gshift's decoder, the 3-input sum of S + 3 was a critical path
    half = stage.reg(Const(1) << (gshift - 1)[:unsigned_width(cfg.grad_shift_max)],
                     name="s2_half")

    rounded = stage.reg((phi << split) + plo + half, name="s3_round")
    gshift_s3 = stage.reg(gshift_s2, name="s3_gshift")
    return stage.reg((rounded >> gshift_s3)[:cfg.interp.width + 1], name="s4_grad")


def _start_value(stage, cfg, grad, keep):
    """Steps S + 5 to S + 7: the lane's share of twice the start value,
    modulo 2^(K + 1): x lanes (a_lo + a_hi) << frac + fx Gx; y lanes fy Gy
    (their sum, halved, is the value at column 0 of the first visible row,
    see :func:`hshade.model.setup.start_value`)."""
    base = Mux(keep.axis, 0, keep.asum << cfg.attr_frac)
    return start_share(stage, keep.factor, grad, base, cfg.interp.width + 1)


# -- the record --------------------------------------------------------------

def _gather(m, cfg, rec_out, l_adv, lanes, ready_next, probes):
    """The lanes gathered into the record register, lane by lane, and the
    lanes' enable ``l_adv``: they advance only when the record register is
    free or being taken, so a waiting record never changes."""
    k_width = cfg.interp.width
    rec = field_registers(m, rec_out.payload, name="rec")
    # bit 0 of each x lane's share: the start is the two shares' sum halved
    share_low = Signal(RASTER_CHANNELS, name="rec_sharelow", reset_less=True)
    lane, side, keep = lanes.lane, lanes.side, lanes.keep
    grad, share, eres = lanes.grad, lanes.share, lanes.edge
    arrive = l_adv & lane.valid
    ln = lane.lane
    with m.If(arrive):
        for c in range(RASTER_CHANNELS):
            ch = rec.chan[c]
            with m.If(ln == 2 * c):
                m.d.sync += [ch.dx.eq(grad[:k_width]), ch.start.eq(share[1:]),
                             ch.lo.eq(keep.ext), share_low[c].eq(share[0])]
            with m.If(ln == 2 * c + 1):
                m.d.sync += [ch.dy.eq(grad[:k_width]), ch.hi.eq(keep.ext),
                             ch.start.eq(ch.start + share[1:] + (share_low[c] & share[0]))]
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
        load_ahead(m, l_adv, ~valid_next | ready_next, free, probes=probes)
    with m.If(done):
        m.d.sync += [rec_out.valid.eq(1), rec.y_start.eq(side.tri7.y_start),
                     rec.y_switch.eq(side.tri7.y_switch), rec.y_end.eq(side.tri7.y_end)]
    with m.Elif(rec_out.ready):
        m.d.sync += rec_out.valid.eq(0)


def _busy(m, tri_in, rec_out, tri):
    """Triangles in flight: taken, and not yet dropped (an empty one leaves
    the last triangle step at once) or delivered."""
    depth = TRIANGLE_STAGES + LANE_STAGES // RASTER_LANES + 3
    inflight = Signal(range(depth + 1), name="inflight")
    came = tri_in.valid & tri_in.ready
    dropped = tri.valid & tri.empty
    delivered = rec_out.valid & rec_out.ready
    m.d.sync += inflight.eq(inflight + came - dropped - delivered)
    return inflight != 0
