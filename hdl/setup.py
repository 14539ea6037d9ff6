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

from amaranth.hdl import Module, Signal, Mux, Cat, Const, Value, signed, unsigned
from amaranth.lib import wiring, stream
from amaranth.lib.data import StructLayout, ArrayLayout, UnionLayout
from amaranth.lib.wiring import In, Out

from ..formats import (RasterConfig, SCREEN, SCREEN_DEPTH, ATTR, EDGE_X, EDGE_TERM, EDGE_STEP,
                       RASTER_ATTRS, RASTER_CHANNELS, RASTER_LANES, unsigned_width)
from .divider import DIVIDER_LATENCY, divider_datapath
from .pipeline import Stage, field_registers, load_ahead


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


def mul_terms(a, b, width, *, a_signed):
    """The partial products of ``a * b`` modulo 2^width, for a multiplier in
    logic (shift and add, no DSP block): ``a`` narrow (signed or not),
    ``b`` wide (only its low ``width`` bits matter)."""
    a, b = Value.cast(a), Value.cast(b)[:width]
    n = a.shape().width
    terms = []
    for k in range(n):
        term = Mux(a[k], (b << k)[:width], 0)
        if a_signed and k == n - 1:
            term = (-term)[:width]           # the sign bit weighs -2^(n-1)
        terms.append(term)
    return terms


def sum_mod(terms, width):
    """A balanced adder tree, modulo 2^width."""
    terms = [Value.cast(t) for t in terms] or [Const(0, width)]
    while len(terms) > 1:
        terms = [(terms[k] + terms[k + 1])[:width] if k + 1 < len(terms) else terms[k]
                 for k in range(0, len(terms), 2)]
    return terms[0][:width]


def groups(terms, size):
    """``terms`` in runs of ``size``."""
    return [terms[k:k + size] for k in range(0, len(terms), size)]


def leading_one_tree(x):
    """Position of the most significant set bit of ``x`` (0 for 0), as a
    tree of depth log2(width) rather than a chain of multiplexers."""
    x = Value.cast(x)
    width = 1 << max(1, (x.shape().width - 1).bit_length())
    x = x.as_unsigned()[:width] if x.shape().width >= width else Cat(x, Const(0, width - len(x)))

    def node(v):
        n = len(v)
        if n == 1:
            return Const(0, 1), v[0]
        lo_pos, lo_any = node(v[:n // 2])
        hi_pos, hi_any = node(v[n // 2:])
        bits = (n // 2 - 1).bit_length()
        pos = Mux(hi_any, Cat(hi_pos[:bits], Const(1, 1)), Cat(lo_pos[:bits], Const(0, 1)))
        return pos, lo_any | hi_any
    return node(x)[0]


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
    k_width = cfg.interp.width
    row = unsigned(cfg.row_width)
    delta = signed(cfg.delta_width)
    chan_s = signed(cfg.channel_width)
    dchan_s = signed(cfg.channel_delta_width)
    div = cfg.divider

    t_adv, l_adv = Signal(init=1, name="tri_adv"), Signal(init=1, name="lane_adv")
    tstage, lstage = Stage(m, t_adv, platform=platform), Stage(m, l_adv, platform=platform)

    # -- triangle pipeline ------------------------------------------------
    tri = tri_in.payload
    verts = [tri.v[k] for k in range(3)]
    ys = [v.y for v in verts]

    # 0: the order of the vertices' y (ties by input position)
    raw0 = [tstage.reg(v.as_value(), name=f"t0_v{k}") for k, v in enumerate(verts)]
    before = {(j, k): tstage.reg((ys[j] <= ys[k]) if j < k else (ys[j] < ys[k]),
                                 name=f"t0_before{j}{k}")
              for j in range(3) for k in range(3) if j < k}
    tag0 = tstage.reg(tri.tag, name="t0_tag")
    valid = tstage.reg(tri_in.valid, name="t0_valid", control=True)

    # 1: sorted by y
    def is_before(j, k):
        return before[(j, k)] if j < k else ~before[(k, j)]
    ranks = [sum(is_before(j, k) for j in range(3) if j != k) for k in range(3)]
    srt = []
    for k in range(3):
        pick = Mux(ranks[0] == k, raw0[0], Mux(ranks[1] == k, raw0[1], raw0[2]))
        srt.append(tstage.reg(pick, name=f"t1_v{k}", shape=VERTEX))
    tag1 = tstage.reg(tag0, name="t1_tag")
    valid = tstage.reg(valid, name="t1_valid", control=True)
    v0, v1, v2 = srt

    # 2: differences, rows, bounding box; each vertex's channel values
    # (depth, widened to signed, then the attributes)
    x0, y0, x1, y1, x2, y2 = v0.x, v0.y, v1.x, v1.y, v2.x, v2.y
    geo2 = _bundle(tstage, StructLayout({
        "x0": SCREEN.shape, "y0": SCREEN.shape, "x1": SCREEN.shape, "y1": SCREEN.shape,
        "y2": SCREEN.shape, "dx1": delta, "dy1": delta, "dx2": delta, "dy2": delta, "dx12": delta, "dy12": delta,
        "y_start": signed(SCREEN.width), "y_end": signed(SCREEN.width), "off_x": 1,
    }), {
        "x0": x0, "y0": y0, "x1": x1, "y1": y1, "y2": y2,
        "dx1": x1 - x0, "dy1": y1 - y0, "dx2": x2 - x0, "dy2": y2 - y0,
        "dx12": x2 - x1, "dy12": y2 - y1,
        "y_start": Mux(y0 < 0, 0, y0), "y_end": Mux(y2 > cfg.height, cfg.height, y2),
        # the bounding box misses the viewport's pixel centres
        "off_x": ((x0 <= 0) & (x1 <= 0) & (x2 <= 0))
                 | ((x0 >= cfg.width) & (x1 >= cfg.width) & (x2 >= cfg.width)),
    }, name="t2_geo")
    vals_layout = ArrayLayout(ArrayLayout(chan_s, 3), RASTER_CHANNELS)
    vals2 = Signal(vals_layout, name="t2_vals", reset_less=True)
    with m.If(t_adv):
        for k, v in enumerate(srt):
            m.d.sync += vals2[0][k].eq(Cat(v.z, Const(0, 1)).as_signed())
            m.d.sync += [vals2[1 + a][k].eq(v.attr[a]) for a in range(RASTER_ATTRS)]
    tag2 = tstage.reg(tag1, name="t2_tag")
    valid = tstage.reg(valid, name="t2_valid", control=True)

    # 3: area products; the switch row; the edges' visibility and the rows
    # they skip above the viewport
    g = geo2
    edge_ends = [(g.y0, g.y2), (g.y0, g.y1), (g.y1, g.y2)]
    edge_layout3 = StructLayout({"vis": 1, "skip": unsigned(SCREEN.width)})
    edges3 = []
    for e, (yt, yb) in enumerate(edge_ends):
        # a visible row: max(yt, 0) < min(yb, height), as compares side by side
        edges3.append(_bundle(tstage, edge_layout3, {
            "vis": (yt < yb) & (yb > 0) & (yt < cfg.height),
            "skip": Mux(yt < 0, -yt, 0),
        }, name=f"t3_edge{e}"))
    p1 = tstage.product(g.dx1, g.dy2, name="t3_p1")
    p2 = tstage.product(g.dx2, g.dy1, name="t3_p2")
    y_sw = Mux(g.y1 < g.y_start, g.y_start, Mux(g.y1 > g.y_end, g.y_end, g.y1))
    y_switch3 = tstage.reg(y_sw, name="t3_yswitch", shape=signed(SCREEN.width))
    empty3 = tstage.reg(g.off_x | (g.y_start >= g.y_end), name="t3_empty")

    def carry_t(n, views):
        return [_carry(tstage, v, 1, name=f"t{n}_{k}") for k, v in enumerate(views)]
    geo3, vals3 = carry_t(3, [geo2, vals2])
    tag3 = tstage.reg(tag2, name="t3_tag")
    valid = tstage.reg(valid, name="t3_valid", control=True)

    # 4: the area, its sign
    area = p1 - p2
    area4 = tstage.reg(area, name="t4_area", shape=signed(cfg.area_width))
    narea4 = tstage.reg(p2 - p1, name="t4_narea", shape=signed(cfg.area_width))
    empty4 = tstage.reg(empty3 | (area == 0), name="t4_empty")
    mag_width = cfg.area_width - 1
    geo4, vals4, *edges4 = carry_t(4, [geo3, vals3] + edges3)
    y_switch4 = tstage.reg(y_switch3, name="t4_yswitch")
    tag4 = tstage.reg(tag3, name="t4_tag")
    valid = tstage.reg(valid, name="t4_valid", control=True)

    # 5: the leading one of |area|
    mag = Mux(area4 < 0, narea4, area4)[:mag_width]
    msb5 = tstage.reg(leading_one_tree(mag), name="t5_msb", shape=range(mag_width))
    mag5 = tstage.reg(mag, name="t5_mag")
    neg5 = tstage.reg(area4 < 0, name="t5_neg")
    empty5 = tstage.reg(empty4, name="t5_empty")
    geo5, vals5, *edges5 = carry_t(5, [geo4, vals4] + edges4)
    y_switch5 = tstage.reg(y_switch4, name="t5_yswitch")
    tag5 = tstage.reg(tag4, name="t5_tag")
    valid = tstage.reg(valid, name="t5_valid", control=True)

    # 6: |area| normalized to AREA_NORM_BITS bits (truncated), and its shift
    top = mag_width - 1
    norm = (mag5 << (top - msb5)[:unsigned_width(top)])[:mag_width]
    area_n6 = tstage.reg(norm[mag_width - cfg.AREA_NORM_BITS:], name="t6_arean")
    shift6 = tstage.reg(msb5 - (cfg.AREA_NORM_BITS - 1), name="t6_ashift", shape=signed(6))
    neg6 = tstage.reg(neg5, name="t6_neg")
    empty6 = tstage.reg(empty5, name="t6_empty")
    geo6, vals6, *edges6 = carry_t(6, [geo5, vals5] + edges5)
    y_switch6 = tstage.reg(y_switch5, name="t6_yswitch")
    tag6 = tstage.reg(tag5, name="t6_tag")
    valid5, valid6 = valid, tstage.reg(valid, name="t6_valid", control=True)

    # -- the serializer: RASTER_LANES lanes per triangle ------------------
    lane = Signal(range(RASTER_LANES), name="lane")
    last_lane = lane == RASTER_LANES - 1
    # the lane stage's first registers have a skid register: a lane issues
    # whenever none is held, so that the triangle pipeline's enable (and
    # ``tri_in.ready``) depends on registers only, not on the lane
    # pipeline's, which the walker's record intake drives
    held = Signal(name="l0_held")

    def triangle_free(valid6, empty6, last_lane, held):
        """The triangle steps' enable: the last one is empty, or its
        triangle leaves (dropped, or its last lane issued)."""
        return ~valid6 | empty6 | (last_lane & ~held)
    issue = valid6 & ~empty6 & ~held
    # t_adv, read by some 2,500 flip-flops and by the stream in front
    # (tri_in.ready), is a register loaded with its value on the next
    # state: as logic after `held` and the lane count, its net was on the
    # path from them into the skid buffer before the rasterizer (10.6 ns,
    # 8.8 of them routing)
    lane_next = Mux(issue, Mux(last_lane, 0, lane + 1), lane)
    held_next = Mux(l_adv, 0, Mux(issue, 1, held))
    m.d.sync += [lane.eq(lane_next), held.eq(held_next)]
    load_ahead(m, t_adv, triangle_free(Mux(t_adv, valid5, valid6), Mux(t_adv, empty5, empty6),
                                       lane_next == RASTER_LANES - 1, held_next),
               triangle_free(valid6, empty6, last_lane, held), probes=probes)
    m.d.comb += tri_in.ready.eq(t_adv)

    def issued(layout, fields, *, name, control=False):
        return _skid_bundle(lstage, held, layout, fields, name=name, control=control)

    g = geo6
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

    # lanes 0 and 7 have no edge: their side fields carry the triangle's own
    tri0_layout = StructLayout({"ashift": signed(6), "left_long": 1,
                                "tag": unsigned(cfg.tag_width)})
    tri7_layout = StructLayout({"y_start": row, "y_switch": row, "y_end": row})
    edge_side = StructLayout({"num": signed(26), "dy": unsigned(SCREEN.width),
                              "xt": SCREEN.shape, "vis": 1, "even": 1})
    side_layout = UnionLayout({"edge": edge_side, "tri0": tri0_layout, "tri7": tri7_layout})
    lane_layout = StructLayout({"valid": 1, "lane": range(RASTER_LANES)})

    lane0 = issued(lane_layout, {"valid": issue, "lane": lane}, name="l0_lane", control=True)
    op0 = issued(StructLayout({
        "xt": SCREEN.shape, "dx": delta, "dy": unsigned(SCREEN.width), "vis": 1,
        "skip": unsigned(SCREEN.width), "jump": 1, "area_n": unsigned(cfg.AREA_NORM_BITS),
    }), {
        "xt": by_edge([op[0] for op in edge_ops]), "dx": by_edge([op[1] for op in edge_ops]),
        "dy": by_edge([op[2] for op in edge_ops]), "vis": by_edge([e.vis for e in edges6]),
        "skip": by_edge([e.skip for e in edges6]), "jump": lane >= 4, "area_n": area_n6,
    }, name="l0_op")
    tri0 = issued(tri0_layout, {"ashift": shift6, "left_long": ~neg6, "tag": tag6},
                  name="l0_tri0")
    tri7 = issued(tri7_layout, {"y_start": g.y_start, "y_switch": y_switch6,
                                "y_end": g.y_end}, name="l0_tri7")
    # the start value's factor: -x0 or y_start - y0, and v1's and v2's
    # offsets from v0 on the lane's own axis
    anchor_fields = {"base": signed(SCREEN.width + 1), "d1": delta, "d2": delta}
    ch0 = issued(StructLayout({
        "a": ArrayLayout(chan_s, 3), "u": delta, "v": delta, "axis": 1, "flip": 1,
        **anchor_fields,
    }), {
        "a": by_channel([vals6[c].as_value() for c in range(RASTER_CHANNELS)]),
        # x gradient: da1 dy2 - da2 dy1; y gradient: -(da1 dx2 - da2 dx1);
        # both negated for a negative area (|area| is divided)
        "u": Mux(axis, g.dx2, g.dy2), "v": Mux(axis, g.dx1, g.dy1), "axis": axis,
        "flip": neg6 ^ axis,
        "base": Mux(axis, g.y_start - g.y0, -g.x0),
        "d1": Mux(axis, g.dy1, g.dx1), "d2": Mux(axis, g.dy2, g.dx2),
    }, name="l0_chan")

    # -- lane pipeline --------------------------------------------------------
    # 1: m's product and half-term; the channel's differences and range end
    e = op0
    op1 = _bundle(lstage, StructLayout({
        "half": signed(SCREEN.width + 2), "dx": delta,
        "dy": unsigned(SCREEN.width), "xt": SCREEN.shape, "vis": 1, "even": 1, "jump": 1,
    }), {"half": (e.dx - e.dy - 1) >> 1, "dx": e.dx, "dy": e.dy,
         "xt": e.xt, "vis": e.vis, "even": ~(e.dx - e.dy)[0], "jump": e.jump},
        name="l1_op")
    mprod1 = lstage.product(e.skip, e.dx, name="l1_mprod")
    tri0_1, tri7_1 = _carry(lstage, tri0, 1, name="l1_tri0"), _carry(lstage, tri7, 1, name="l1_tri7")
    area_n1 = lstage.reg(e.area_n, name="l1_arean")
    c0 = ch0
    a0, a1, a2 = c0.a[0], c0.a[1], c0.a[2]
    chan1 = _bundle(lstage, StructLayout({
        "a": ArrayLayout(chan_s, 3), "lt01": 1, "lt02": 1, "lt12": 1,
        "da1": dchan_s, "da2": dchan_s, "u": delta, "v": delta, "axis": 1, "flip": 1,
        **anchor_fields,
    }), {"a": c0.a, "lt01": a0 < a1, "lt02": a0 < a2, "lt12": a1 < a2,
         "da1": a1 - a0, "da2": a2 - a0, "u": c0.u, "v": c0.v,
         "axis": c0.axis, "flip": c0.flip, **{k: c0[k] for k in anchor_fields}},
        name="l1_chan")
    lane1 = _carry(lstage, lane0, 1, name="l1_lane", control=True)

    # 2: the divider's dividend: dx (lanes 1..3), m = skip dx + floor((dx -
    # dy - 1) / 2) (lanes 4..6; 0 for an edge with no visible row, whose
    # skip may reach past it); lanes 0 and 7 carry the triangle's own fields
    # instead. The numerator's products.
    side2 = Signal(side_layout, name="l2_side", reset_less=True)
    with m.If(l_adv):
        with m.Switch(lane1.lane):
            with m.Case(0):
                m.d.sync += side2.tri0.eq(tri0_1)
            with m.Case(RASTER_LANES - 1):
                m.d.sync += side2.tri7.eq(tri7_1)
            with m.Default():
                o1 = op1
                m.d.sync += [side2.edge.num.eq(Mux(o1.jump, Mux(o1.vis, mprod1 + o1.half, 0),
                                                   o1.dx)),
                             side2.edge.dy.eq(o1.dy), side2.edge.xt.eq(o1.xt),
                             side2.edge.vis.eq(o1.vis), side2.edge.even.eq(o1.even)]
    area_n2 = lstage.reg(area_n1, name="l2_arean")
    pa = lstage.product(chan1.da1, chan1.u, name="l2_pa")
    pb = lstage.product(chan1.da2, chan1.v, name="l2_pb")
    flip2 = lstage.reg(chan1.flip, name="l2_flip")
    # the channel's range end: the smallest vertex value (x lanes) or the
    # largest (y lanes); the plane's anchor, the midpoint of the edge
    # between those two vertices: the sum of their values and the lane's
    # factor of its gradient in twice the start value
    c1 = chan1
    lts = (c1.lt01, c1.lt02, c1.lt12)
    smallest, largest = extremes(*lts, [c1.a[k] for k in range(3)])
    d_low, d_high = extremes(*lts, [0, c1.d1, c1.d2])
    factor_width = cfg.start_factor_width
    keep2 = _bundle(lstage, StructLayout({
        "asum": signed(cfg.channel_width + 1), "ext": chan_s, "axis": 1,
        "factor": signed(factor_width),
    }), {"asum": smallest + largest, "ext": Mux(c1.axis, largest, smallest), "axis": c1.axis,
         "factor": anchor_factor(c1.base, d_low, d_high, factor_width)}, name="l2_keep")
    lane2 = _carry(lstage, lane1, 1, name="l2_lane", control=True)

    # 3: the divider's operands, registered: about 2^23 / area_n (lane 0,
    # the reciprocal, cfg.recip_dividend),
    # |dx| / dy or |m| / dy (lanes 1..6); the gradient's numerator
    num2 = side2.edge.num
    div_a = lstage.reg(Mux(lane2.lane == 0, cfg.recip_dividend,
                           Mux(num2 < 0, -num2, num2)[:div.a_width]),
                       name="l3_diva", shape=unsigned(div.a_width))
    div_b = lstage.reg(Mux(lane2.lane == 0, area_n2, side2.edge.dy), name="l3_divb",
                       shape=unsigned(div.b_width))
    numer = lstage.reg(Mux(flip2, pb - pa, pa - pb), name="l3_numer",
                       shape=signed(cfg.numer_width))

    # the divider, from step 3 to step 3 + DIVIDER_LATENCY (S)
    quot, _ = divider_datapath(div, lstage, div_a, div_b, name="div")
    dl = DIVIDER_LATENCY
    numer = lstage.delay(numer, dl, name="l_numer")
    keep = _carry(lstage, keep2, dl + 1, name="l_keep")
    side = _carry(lstage, side2, dl + 1, name="l_side")
    lanes = _carry(lstage, lane2, dl + 1, name="l_lane", control=True)

    # S + 1: the quotient rounded to an integer, signed; lane 0's reciprocal
    # caught for the lanes that follow (a quotient of 2^18 or more is
    # halved, with one more shift)
    qf = cfg.RECIP_QUOT_FRAC
    rounded_q = ((quot + (1 << (qf - 1))) >> qf)[:EDGE_X.width - 1]
    approx_s1 = lstage.reg(Mux(side.edge.num < 0, -rounded_q, rounded_q), name="s1_approx",
                           shape=signed(EDGE_X.width))
    recip = Signal(cfg.RECIP_WIDTH, name="s1_recip", reset_less=True)
    gshift = Signal(range(cfg.grad_shift_min, cfg.grad_shift_max + 1), name="s1_gshift",
                    reset_less=True)
    over = quot[cfg.RECIP_WIDTH]
    with m.If(l_adv & lanes.valid & (lanes.lane == 0)):
        m.d.sync += [
            recip.eq(Mux(over, quot[1:cfg.RECIP_WIDTH + 1], quot[:cfg.RECIP_WIDTH])),
            gshift.eq(cfg.grad_shift_base + side.tri0.ashift - over),
        ]
    numer_s1 = lstage.reg(numer, name="s1_numer")
    lane_s1, side_s1, keep_s1 = _carry_lane(lstage, lanes, side, keep, 1, step="s1")

    # S + 2: the correction's product; the gradient's product, in two halves
    # of the numerator (two 18 x 18 multipliers)
    edge = side_s1.edge
    qprod_s2 = lstage.product(approx_s1, edge.dy, name="s2_qprod")
    approx_s2 = lstage.reg(approx_s1, name="s2_approx")
    split = (cfg.numer_width + 1) // 2
    plo_s2 = lstage.product(numer_s1[:split], recip, name="s2_plo")
    phi_s2 = lstage.product(numer_s1[split:].as_signed(), recip, name="s2_phi")
    gshift_s2 = lstage.reg(gshift, name="s2_gshift")
    # the rounding constant of the shift, decoded a step early (in S + 3,
    # gshift's decoder and the 3-input sum were one 10.5 ns path)
    half_s2 = lstage.reg(Const(1) << (gshift - 1)[:unsigned_width(cfg.grad_shift_max)],
                         name="s2_half")
    lane_s2, side_s2, keep_s2 = _carry_lane(lstage, lane_s1, side_s1, keep_s1, 1, step="s2")

    # S + 3: the remainder; the gradient's product and its rounding
    corr = signed(EDGE_X.width + 1)
    rem_s3 = lstage.reg(side_s2.edge.num - qprod_s2, name="s3_rem", shape=corr)
    approx_s3 = lstage.reg(approx_s2, name="s3_approx")
    round_s3 = lstage.reg((phi_s2 << split) + plo_s2 + half_s2, name="s3_round")
    gshift_s3 = lstage.reg(gshift_s2, name="s3_gshift")
    lane_s3, side_s3, keep_s3 = _carry_lane(lstage, lane_s2, side_s2, keep_s2, 1, step="s3")

    # S + 4: the correction to the exact floor; the gradient, modulo
    # 2^(K + 1)
    qq, rr = _fix(approx_s3, rem_s3, side_s3.edge.dy)
    quot_s4 = lstage.reg(qq, name="s4_quot", shape=signed(EDGE_X.width))
    rem_s4 = lstage.reg(rr, name="s4_rem", shape=unsigned(SCREEN.width))
    grad_s4 = lstage.reg((round_s3 >> gshift_s3)[:k_width + 1], name="s4_grad")
    lane_s4, side_s4, keep_s4 = _carry_lane(lstage, lane_s3, side_s3, keep_s3, 1, step="s4")

    # S + 5: the edge's step (lanes 1..3) or start (lanes 4..6)
    ed = side_s4.edge
    eres_layout = UnionLayout({
        "step": StructLayout({"step": EDGE_STEP.shape, "inc": EDGE_TERM.shape,
                              "den": EDGE_TERM.shape}),
        "start": StructLayout({"x": EDGE_X.shape, "err": EDGE_TERM.shape}),
    })
    eres_s5 = Signal(eres_layout, name="s5_edge", reset_less=True)
    with m.If(l_adv):
        with m.If(~ed.vis):
            m.d.sync += eres_s5.eq(0)
        with m.Elif(lane_s4.lane >= 4):
            m.d.sync += [eres_s5.start.x.eq(ed.xt + quot_s4 + 1),
                         eres_s5.start.err.eq(((ed.dy - rem_s4) << 1) - 1 - ed.even)]
        with m.Else():
            m.d.sync += [eres_s5.step.step.eq(quot_s4), eres_s5.step.inc.eq(rem_s4 << 1),
                         eres_s5.step.den.eq(ed.dy << 1)]

    # S + 5..7: the lane's share of twice the start value, modulo 2^(K + 1):
    #   x lanes: (a_lo + a_hi) << frac + fx Gx; y lanes: fy Gy
    # (their sum, halved, is the value at column 0 of the first visible row,
    # see hshade.model.setup.start_value)
    twice_width = k_width + 1
    base = Mux(keep_s4.axis, 0, keep_s4.asum << cfg.attr_frac)
    share_s7 = start_share(lstage, keep_s4.factor, grad_s4, base, twice_width)
    grad_s7 = lstage.delay(grad_s4, 3, name="s7_grad")
    lane_s7, side_s7, keep_s7 = _carry_lane(lstage, lane_s4, side_s4, keep_s4, 3, step="s7")
    eres_s7 = _carry(lstage, eres_s5, 2, name="s7_edge")

    # -- gather the lanes into the record register ----------------------
    # The record register is written lane by lane; the lanes advance only
    # when it is free or being taken, so a waiting record never changes.
    rec = field_registers(m, rec_out.payload, name="rec")
    free = ~rec_out.valid | rec_out.ready
    # bit 0 of each x lane's share: the start is the two shares' sum halved
    share_low = Signal(RASTER_CHANNELS, name="rec_sharelow", reset_less=True)
    arrive = l_adv & lane_s7.valid
    ln = lane_s7.lane
    with m.If(arrive):
        for c in range(RASTER_CHANNELS):
            ch = rec.chan[c]
            with m.If(ln == 2 * c):
                m.d.sync += [ch.dx.eq(grad_s7[:k_width]), ch.start.eq(share_s7[1:]),
                             ch.lo.eq(keep_s7.ext), share_low[c].eq(share_s7[0])]
            with m.If(ln == 2 * c + 1):
                m.d.sync += [ch.dy.eq(grad_s7[:k_width]), ch.hi.eq(keep_s7.ext),
                             ch.start.eq(ch.start + share_s7[1:]
                                         + (share_low[c] & share_s7[0]))]
        for k in range(3):
            with m.If(ln == 1 + k):
                m.d.sync += [rec.edge[k].step.eq(eres_s7.step.step),
                             rec.edge[k].inc.eq(eres_s7.step.inc),
                             rec.edge[k].den.eq(eres_s7.step.den)]
            with m.If(ln == 4 + k):
                m.d.sync += [rec.edge[k].x.eq(eres_s7.start.x),
                             rec.edge[k].err.eq(eres_s7.start.err)]
        with m.If(ln == 0):
            m.d.sync += [rec.tag.eq(side_s7.tri0.tag), rec.left_long.eq(side_s7.tri0.left_long)]
    done = arrive & (ln == RASTER_LANES - 1)
    if ready_next is None:
        m.d.comb += l_adv.eq(free)
    else:
        valid_next = done | (rec_out.valid & ~rec_out.ready)
        load_ahead(m, l_adv, ~valid_next | ready_next, free, probes=probes)
    with m.If(done):
        m.d.sync += [rec_out.valid.eq(1), rec.y_start.eq(side_s7.tri7.y_start),
                     rec.y_switch.eq(side_s7.tri7.y_switch), rec.y_end.eq(side_s7.tri7.y_end)]
    with m.Elif(rec_out.ready):
        m.d.sync += rec_out.valid.eq(0)

    # triangles in flight: taken, and not yet dropped or delivered
    depth = TRIANGLE_STAGES + LANE_STAGES // RASTER_LANES + 3
    inflight = Signal(range(depth + 1), name="inflight")
    came = tri_in.valid & tri_in.ready
    dropped = valid6 & empty6     # (an empty one leaves the last step at once)
    delivered = rec_out.valid & rec_out.ready
    m.d.sync += inflight.eq(inflight + came - dropped - delivered)
    return inflight != 0
