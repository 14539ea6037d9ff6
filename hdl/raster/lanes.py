"""The set-up's lane steps (lanes through the divider): each lane's
operands, the one divider, the edge lanes' exact quotient and remainder,
the channel lanes' gradients and their shares of the start value."""

from types import SimpleNamespace

from amaranth.hdl import Signal, Mux, Cat, Const, signed, unsigned

from ...formats import unsigned_width
from ..arith import groups, mul_terms, sum_mod
from ..divider import divider_datapath
from .bundles import ANCHOR_FIELDS, LANES, bundle, setup_bundles


__all__ = ["lane_steps", "extremes", "anchor_factor", "start_share"]


def lane_steps(stage, cfg, lay, lanes):
    """The lane steps on ``stage`` from the issued ``lanes``
    (:func:`.issue.issue_lanes`): a namespace of the lane stage's outputs
    (``side``, ``keep``, ``grad``, ``share``, ``edge``) and the ``lane``
    at its last step, which the gather takes."""
    first = _lane_first(stage, cfg, lay, lanes)
    ops = _divider_operands(stage, cfg, lay, first)
    keep = _channel_ends(stage, cfg, lay, first)
    quot, _ = divider_datapath(cfg.divider, stage, ops.div_a, ops.div_b, name="div")

    edge = _edge_result(stage, cfg, quot, ops)
    grad = _gradient(stage, cfg, quot, ops)
    share = _start_value(stage, cfg, grad, keep)
    return SimpleNamespace(**stage.outputs({"side": ops.side, "keep": keep, "grad": grad,
                                            "share": share, "edge": edge}),
                           lane=stage.at(ops.lane, stage.latency, name="lane", control=True))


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
            op=bundle(stage, lay.op1, {
                "dterm": _dy_term(cfg, e.xt[:bits], e.dy, lay.op1["dterm"].shape.width),
                "dx": e.dx, "dy": e.dy, "xi": e.xt[bits:].as_signed(), "vis": e.vis,
                "multi": e.multi, "jump": e.jump,
            }, name="op"),
            mprod=stage.product(Cat(e.t0, e.skip), e.dx, name="mprod"),
            chan=bundle(stage, lay.chan1, {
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
                with m.Case(LANES.reciprocal):
                    m.d.sync += side.tri0.eq(tri0)
                with m.Case(LANES.rows):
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
        num, first_lane = side.edge.num, stage.at(lane, name="lane", control=True).lane == LANES.reciprocal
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
        return bundle(stage, lay.keep, {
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
            result = Signal(setup_bundles(cfg).result, name=stage.full_name("edge"), reset_less=True)
            with m.If(stage.advance):
                with m.If(~ed.vis):
                    m.d.sync += result.eq(0)
                with m.Elif(number >= LANES.edge_start[0]):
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
        with m.If(stage.advance & lane.valid & (lane.lane == LANES.reciprocal)):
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
