"""The set-up's record: the lanes gathered into the record register,
lane by lane, the lanes' enable, and the set-up's busy count."""

from amaranth.hdl import Signal
from amaranth.lib.data import ArrayLayout

from ...formats import RASTER_CHANNELS
from ..pipeline import can_take, field_registers, load_ahead
from .bundles import LANES


__all__ = ["gather", "busy_count"]


def gather(m, cfg, rec_out, l_adv, lanes, ready_next, platform):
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
            with m.If(ln == LANES.channel(c, 0)):
                m.d.sync += [ch.dx.eq(grad[:k_width]), ch.start.eq(share[low:]),
                             ch.lo.eq(keep.ext), share_low[c].eq(share[:low])]
            with m.If(ln == LANES.channel(c, 1)):
                carry = (share_low[c] + share[:low]) >> low
                m.d.sync += [ch.dy.eq(grad[:k_width]), ch.hi.eq(keep.ext),
                             ch.start.eq(ch.start + share[low:] + carry)]
        for k in range(3):
            with m.If(ln == LANES.edge_step[k]):
                m.d.sync += [rec.edge[k].step.eq(eres.step.step),
                             rec.edge[k].inc.eq(eres.step.inc),
                             rec.edge[k].den.eq(eres.step.den)]
            with m.If(ln == LANES.edge_start[k]):
                m.d.sync += [rec.edge[k].x.eq(eres.start.x), rec.edge[k].err.eq(eres.start.err)]
        with m.If(ln == LANES.reciprocal):
            m.d.sync += [rec.tag.eq(side.tri0.tag), rec.left_long.eq(side.tri0.left_long)]

    done = arrive & (ln == LANES.rows)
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


def busy_count(m, tri_in, rec_out, tri, depth):
    """Triangles in flight (at most ``depth``): taken, and not yet dropped
    (an empty one leaves the last triangle step at once) or delivered."""
    inflight = Signal(range(depth + 1), name="inflight")
    came = tri_in.valid & tri_in.ready
    dropped = tri.valid & tri.empty
    delivered = rec_out.valid & rec_out.ready
    m.d.sync += inflight.eq(inflight + came - dropped - delivered)
    return inflight != 0
