"""The lane issuer: :data:`~hshade.formats.RASTER_LANES` lanes per
triangle, one a cycle, from the triangle at the last triangle step into
the lane steps' input behind a skid register; and the triangle steps'
enable."""

from types import SimpleNamespace

from amaranth.hdl import Signal, Mux

from ...formats import RASTER_CHANNELS, RASTER_LANES
from ..pipeline import load_ahead
from .bundles import LANES, Lane, skid_bundle


__all__ = ["lane_counter", "issue_lanes"]


def _triangle_free(valid, empty, last_lane, held):
    """The triangle steps' enable: the last one is empty, or its triangle
    leaves (dropped, or its last lane issued)."""
    return ~valid | empty | (last_lane & ~held)


def lane_counter(m, tri, t_adv, l_adv, platform):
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


def issue_lanes(stage, cfg, lay, tri, issuer):
    """The lane steps' input (step 0, behind the skid register): the
    lane's number, its edge's operands (lanes 1..6), the triangle's own
    fields (lanes 0 and 7), and its channel's values and factors."""
    lane, g = issuer.lane, tri.geo

    def issued(layout, fields, *, name, control=False):
        return skid_bundle(stage, issuer.held, layout, fields, name=f"issue_{name}",
                            control=control)

    # an edge on the divider: lanes 1..3 its step, lanes 4..6 its start
    edge_ops = [(g.x0, g.dx2, g.dy2), (g.x0, g.dx1, g.dy1), (g.x1, g.dx12, g.dy12)]
    step, start = LANES.edge_step[0], LANES.edge_start[0]
    edge_sel = Mux(lane >= start, lane - start, lane - step)[:2]
    is_edge = (lane >= step) & (lane <= LANES.edge_start[-1])

    def by_edge(values):
        out = 0
        for k, v in enumerate(values):
            out = Mux(edge_sel == k, v, out)
        return Mux(is_edge, out, 0)

    # lane 2c + a is channel c's gradient along axis a (LANES.channel)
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
            "multi": by_edge([e.multi for e in tri.edges]), "jump": lane >= start,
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
