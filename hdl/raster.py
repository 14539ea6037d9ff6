"""Scanline DDA rasterizer: triangles in, fragments out, one per cycle.

:class:`Rasterizer` is the set-up (:class:`hshade.hdl.setup.TriangleSetup`)
feeding the span walker (:class:`SpanWalker`). The walker takes a record,
walks its rows by DDA and each row's span pixel by pixel, and emits a
fragment (x, y, z, attr[3], tag) per cycle while the consumer takes them. Its
model twin is :mod:`hshade.model.raster`.

Walker pipeline, each step with its own valid and *free* (so that bubbles
close up), every *free* from registered state only:

0. *record*: a buffer for the next record, ready while empty, so the set-up
   never waits on the walker's handshakes combinationally.
1. *row*: the current triangle's two active edges (the long one and the
   short one of this half) step one row a cycle (the error-term DDA), each
   channel's column-0 value adds its ``dy``. The next record is loaded in
   the cycle the last row is done.
2. *clip*: the row's span, clipped to the viewport. A row with no pixel is
   dropped here: it costs the row step a cycle and the later steps nothing.
3. *multiply*: ``xs * dx`` for each channel (modulo 2^interp.width), as
   partial sums of a shift-and-add multiplier in logic (no DSP block). Its
   *free* is a register, loaded with the value it will have next, so the
   chain of frees from the output back to the row step is cut in two.
4. *start*: the span's start values, the column-0 value plus those sums.
5. *pixel*: steps x and adds ``dx`` per pixel; takes the next span in the
   cycle it emits the last pixel of the current one, so spans, rows and
   triangles follow each other with no idle cycle.
6. *output*: the values rounded half up to integers and clamped to the
   vertices' range, into the output register, or a skid register while the
   output waits (so the pixel step's enable does not depend on ``o.ready``).
"""

from types import SimpleNamespace

from amaranth.hdl import Module, Signal, Mux, Const, signed, unsigned
from amaranth.lib import wiring, stream
from amaranth.lib.data import StructLayout, ArrayLayout
from amaranth.lib.wiring import In, Out

from ..formats import RasterConfig, SCREEN_DEPTH, ATTR, RASTER_ATTRS, RASTER_CHANNELS, RASTER_LANES
from .pipeline import load_ahead, payload_register
from .arith import groups, mul_terms, sum_mod
from .setup import EDGE, SETUP_LATENCY, record_layout, setup_logic, triangle_layout


__all__ = ["fragment_layout", "WALKER_LATENCY", "walker_logic", "SpanWalker", "Rasterizer"]

#: Cycles from a record offered to an idle walker to its first fragment
#: valid: the record buffer, row, clip, multiply, start, pixel, output.
WALKER_LATENCY = 7


def fragment_layout(cfg):
    return StructLayout({
        "x": unsigned(cfg.x_width), "y": unsigned(cfg.y_width), "z": SCREEN_DEPTH.shape,
        "attr": ArrayLayout(ATTR.shape, RASTER_ATTRS), "tag": unsigned(cfg.tag_width),
    })


def _step(m, dst, src):
    """``dst`` = ``src`` one row down (the error-term DDA)."""
    err = src.err - src.inc
    carry = err < 0
    m.d.sync += [
        dst.x.eq(src.x + src.step + carry),
        dst.err.eq(Mux(carry, err + src.den, err)),
        dst.step.eq(src.step), dst.inc.eq(src.inc), dst.den.eq(src.den),
    ]


class SpanWalker(wiring.Component):
    """Walks set-up records into fragments.

    Parameters
    ----------
    cfg : RasterConfig

    Members
    -------
    i : In(stream.Signature(record_layout(cfg)))
    o : Out(stream.Signature(fragment_layout(cfg)))
    busy : Out(1)
        A record is being walked or a fragment is on its way.
    """
    def __init__(self, cfg):
        self.cfg = cfg
        super().__init__({
            "i": In(stream.Signature(record_layout(cfg))),
            "o": Out(stream.Signature(fragment_layout(cfg))),
            "busy": Out(1),
        })

    latency = WALKER_LATENCY

    def elaborate(self, platform):
        m = Module()
        m.d.comb += self.busy.eq(walker_logic(m, self.cfg, self.i, self.o))
        return m


def _pix_take(pvalid, skid_valid, plast):
    """The pixel step takes the next span: it is empty, or emits its last
    pixel (it emits while the output's skid register is empty)."""
    return ~pvalid | (~skid_valid & plast)


def _m1_free(m1_valid, m2_valid, pvalid, skid_valid, plast):
    """The multiply step can load: it is empty, or the start step can."""
    return ~m1_valid | ~m2_valid | _pix_take(pvalid, skid_valid, plast)


class _WalkerControl:
    """The walker's frees from its control registers (or from their next
    values): the pixel step's ``pix_take`` and ``emit``, the start step's
    ``m2_free``, the clip step's ``clip_free``, the row step's ``row_go``
    and ``fill`` (its data registers load a record)."""
    def __init__(self, *, pvalid, skid_valid, plast, m2_valid, m1_valid, m1_free, clip_valid,
                 clip_has, active, last_row, nxt_valid):
        self.emit = pvalid & ~skid_valid
        self.pix_take = _pix_take(pvalid, skid_valid, plast)
        self.m2_free = ~m2_valid | self.pix_take
        self.clip_free = ~clip_valid | ~clip_has | m1_free    # an empty row is dropped
        self.row_go = active & self.clip_free
        self.fill = ~active | (self.row_go & last_row & nxt_valid)


#: The frees that are also registers, for the data registers' enables.
_ENABLES = ("emit", "pix_take", "m2_free", "clip_free", "row_go", "fill")


#: Their values on the reset state (an idle walker: every step free, none
#: going, the pixel step not emitting).
_RESET_ENABLES = {"emit": 0, "pix_take": 1, "m2_free": 1, "clip_free": 1, "row_go": 0, "fill": 1}


def _enable_registers(m, now, ahead, probes):
    """A register ``en_<name>`` for each of :data:`_ENABLES`, holding its
    value on ``now`` (:func:`~hshade.hdl.pipeline.load_ahead` with its
    value on the next control state ``ahead``)."""
    return SimpleNamespace(**{
        name: load_ahead(m, Signal(init=_RESET_ENABLES[name], name=f"en_{name}"),
                         getattr(ahead, name), getattr(now, name), probes=probes)
        for name in _ENABLES})


def walker_logic(m, cfg, rec_in, frag_out, *, ready_next=None, probes=None):
    """Build the walker into module ``m`` between streams ``rec_in``
    (records) and ``frag_out`` (fragments); returns its busy signal.

    ``ready_next``, if given, is a signal the walker drives with
    ``rec_in.ready``'s value on the next cycle (for the set-up's lanes,
    :func:`~hshade.hdl.setup.setup_logic`). With a dict ``probes``, each of
    the enable registers and ``mul_free`` maps to ``(register, the free it
    must equal)`` there (:func:`~hshade.hdl.pipeline.load_ahead`), for
    tests.

    Every step's *free* depends on registered state only (the output's skid
    register, the pixel step's last-pixel flag, the steps' valid bits): no
    combinational path runs from ``frag_out.ready`` or from one record
    stream to the other."""
    k = cfg.interp.width
    span_layout = StructLayout({
        "y": unsigned(cfg.y_width), "xs": unsigned(cfg.x_width),
        "xe": unsigned(cfg.column_width),
        "v": ArrayLayout(unsigned(k), RASTER_CHANNELS),
        "dx": ArrayLayout(unsigned(k), RASTER_CHANNELS),
        "lo": ArrayLayout(signed(cfg.channel_width), RASTER_CHANNELS),
        "hi": ArrayLayout(signed(cfg.channel_width), RASTER_CHANNELS),
        "tag": unsigned(cfg.tag_width),
    })

    # -- the registers of each step (payloads without reset: only the valid
    # bits and the flags the frees read reset; see hdl.pipeline.Stage) ----
    nxt = Signal(record_layout(cfg), name="next_rec", reset_less=True)
    nxt_valid = Signal(name="next_valid")
    active = Signal(name="row_active")
    y = Signal(cfg.row_width, name="row_y", reset_less=True)
    last_row = Signal(name="row_last")            # y + 1 == y_end
    switch = Signal(name="row_switch")            # y + 1 == y_switch
    cur = Signal(record_layout(cfg), name="row_rec", reset_less=True)      # the record's constants
    long = Signal(EDGE, name="row_long", reset_less=True)
    short = Signal(EDGE, name="row_short", reset_less=True)
    v0 = [Signal(k, name=f"row_v{c}", reset_less=True) for c in range(RASTER_CHANNELS)]
    clip_valid, clip_has = Signal(name="clip_valid"), Signal(name="clip_has")
    cs = Signal(span_layout, name="clip_span", reset_less=True)
    m1_valid = Signal(name="mul_valid")
    m1 = Signal(span_layout, name="mul_span", reset_less=True)
    m2_valid = Signal(name="start_valid")
    m2 = Signal(span_layout, name="start_span", reset_less=True)
    # xs * dx, a multiplier in logic: partial sums of up to 4 partial
    # products at the multiply step, their sum with the column-0 value at the
    # start step
    n_parts = len(groups(list(range(cfg.x_width)), 4))
    m2_parts = [[Signal(k, name=f"start_part{c}_{j}", reset_less=True) for j in range(n_parts)]
                for c in range(RASTER_CHANNELS)]
    pvalid, plast = Signal(name="pix_valid"), Signal(name="pix_last")
    px = Signal(cfg.x_width, name="pix_x", reset_less=True)
    pspan = Signal(span_layout, name="pix_span", reset_less=True)   # y, xe and constants
    pv = [Signal(k, name=f"pix_v{c}", reset_less=True) for c in range(RASTER_CHANNELS)]
    skid_valid = Signal(name="out_skid_valid")
    skid = Signal(fragment_layout(cfg), name="out_skid", reset_less=True)

    # -- the handshakes -----------------------------------------------------
    # The control logic (the valid bits, the row's state) reads the frees
    # computed from the control registers. The data registers' enables are
    # registers of their own, loaded with the same frees of the control
    # registers' next values, so they equal the computed frees on every
    # cycle: the nets that fan out to hundreds of clock enables start at a
    # flip-flop and carry no control path (the chains from the output back
    # through those nets set the clock, docs/raster.md).
    m1_free = Signal(init=1, name="mul_free")
    now = _WalkerControl(pvalid=pvalid, skid_valid=skid_valid, plast=plast, m2_valid=m2_valid,
                         m1_valid=m1_valid, m1_free=m1_free, clip_valid=clip_valid,
                         clip_has=clip_has, active=active, last_row=last_row,
                         nxt_valid=nxt_valid)
    load = (~active | (now.row_go & last_row)) & nxt_valid

    # the control registers' next values; they are loaded here and nowhere
    # else, so the enable registers always hold the frees of them
    taken = frag_out.valid & frag_out.ready
    pvalid_next = Mux(now.pix_take, m2_valid, pvalid)
    skid_valid_next = ~taken & (skid_valid | (now.emit & frag_out.valid))
    plast_next = Mux(now.pix_take, m2.xs + 1 == m2.xe,
                     Mux(now.emit, px + 2 == pspan.xe, plast))
    m2_valid_next = Mux(now.m2_free, m1_valid, m2_valid)
    m1_valid_next = Mux(m1_free, clip_valid & clip_has, m1_valid)
    # (mul_free, read by the control logic too, cuts the chain of frees
    # from the output back to the row step in two)
    m1_free_next = _m1_free(m1_valid_next, m2_valid_next, pvalid_next, skid_valid_next,
                            plast_next)
    has = Signal(name="clip_row_has")             # the row being clipped has a pixel
    clip_valid_next = Mux(now.clip_free, now.row_go, clip_valid)
    clip_has_next = Mux(now.clip_free, has, clip_has)
    active_next = Mux(load, 1, Mux(now.row_go & last_row, 0, active))
    last_row_next = Mux(load, nxt.y_start + 1 == nxt.y_end,
                        Mux(now.row_go, y + 2 == cur.y_end, last_row))
    nxt_valid_next = Mux(rec_in.valid & ~nxt_valid, 1, Mux(load, 0, nxt_valid))
    m.d.sync += [pvalid.eq(pvalid_next), skid_valid.eq(skid_valid_next), plast.eq(plast_next),
                 m2_valid.eq(m2_valid_next), m1_valid.eq(m1_valid_next),
                 clip_valid.eq(clip_valid_next),
                 clip_has.eq(clip_has_next), active.eq(active_next),
                 last_row.eq(last_row_next), nxt_valid.eq(nxt_valid_next)]
    ahead = _WalkerControl(pvalid=pvalid_next, skid_valid=skid_valid_next, plast=plast_next,
                           m2_valid=m2_valid_next, m1_valid=m1_valid_next,
                           m1_free=m1_free_next, clip_valid=clip_valid_next,
                           clip_has=clip_has_next, active=active_next,
                           last_row=last_row_next, nxt_valid=nxt_valid_next)
    load_ahead(m, m1_free, m1_free_next,
               _m1_free(m1_valid, m2_valid, pvalid, skid_valid, plast), probes=probes)
    en = _enable_registers(m, now, ahead, probes)

    # -- 0: the next record -------------------------------------------------
    m.d.comb += rec_in.ready.eq(~nxt_valid)
    if ready_next is not None:
        m.d.comb += ready_next.eq(~nxt_valid_next)
    with m.If(rec_in.valid & ~nxt_valid):
        m.d.sync += nxt.eq(rec_in.payload)

    # -- 1: row: the edges' DDA, the channels' column-0 values --------------
    # The row's data registers (the record, the edges, the column-0 values)
    # load on `fill`, which is also high while the walker is idle with no
    # record waiting, when nothing reads them.
    with m.If(load):
        m.d.sync += [y.eq(nxt.y_start), switch.eq(nxt.y_start + 1 == nxt.y_switch)]
    with m.Elif(now.row_go):
        m.d.sync += [y.eq(y + 1), switch.eq(y + 2 == cur.y_switch)]
    with m.If(en.fill):
        m.d.sync += [
            cur.eq(nxt), long.eq(nxt.edge[0]),
            short.eq(Mux(nxt.y_start < nxt.y_switch, nxt.edge[1].as_value(),
                         nxt.edge[2].as_value())),
        ] + [v0[c].eq(nxt.chan[c].start) for c in range(RASTER_CHANNELS)]
    with m.Elif(en.row_go):
        _step(m, long, long)
        with m.If(switch):
            m.d.sync += short.eq(cur.edge[2])
        with m.Else():
            _step(m, short, short)
        m.d.sync += [v0[c].eq(v0[c] + cur.chan[c].dy) for c in range(RASTER_CHANNELS)]

    # -- 2: clip: the row's span within the viewport --------------------------
    left = EDGE(Mux(cur.left_long, long.as_value(), short.as_value()))
    right = EDGE(Mux(cur.left_long, short.as_value(), long.as_value()))

    def clip(x):
        return Mux(x < 0, 0, Mux(x > cfg.width, cfg.width, x))[:cfg.column_width]
    xs, xe = clip(left.x), clip(right.x)
    # xs < xe, from the unclipped columns (three compares side by side)
    m.d.comb += has.eq((left.x < right.x) & (right.x > 0) & (left.x < cfg.width))
    with m.If(en.clip_free):
        m.d.sync += [
            cs.y.eq(y), cs.xs.eq(xs), cs.xe.eq(xe), cs.tag.eq(cur.tag),
        ] + [cs.v[c].eq(v0[c]) for c in range(RASTER_CHANNELS)] + [
            cs[f][c].eq(cur.chan[c][f]) for f in ("dx", "lo", "hi")
            for c in range(RASTER_CHANNELS)]

    # -- 3: multiply ----------------------------------------------------------
    with m.If(m1_free):
        m.d.sync += m1.eq(cs)

    # -- 4: start -------------------------------------------------------------
    with m.If(en.m2_free):
        m.d.sync += m2.eq(m1)
        for c in range(RASTER_CHANNELS):
            terms = mul_terms(m1.xs, m1.dx[c], k, a_signed=False)
            m.d.sync += [part.eq(sum_mod(grp, k))
                         for part, grp in zip(m2_parts[c], groups(terms, 4))]

    # -- 5: pixel -------------------------------------------------------------
    with m.If(en.pix_take):
        m.d.sync += [px.eq(m2.xs), pspan.eq(m2)]
        # (pix_v holds the value plus half an output LSB, so that rounding
        # is a shift)
        half = Const(1 << (cfg.attr_frac - 1), k)
        m.d.sync += [pv[c].eq(sum_mod([m2.v[c], half] + m2_parts[c], k))
                     for c in range(RASTER_CHANNELS)]
    with m.Elif(en.emit):
        m.d.sync += px.eq(px + 1)
        m.d.sync += [pv[c].eq(pv[c] + pspan.dx[c]) for c in range(RASTER_CHANNELS)]

    # -- 6: output, with a skid register -------------------------------------
    new = Signal(fragment_layout(cfg), name="out_new")
    out = payload_register(m, frag_out.payload, name="out")
    outs = []
    for c in range(RASTER_CHANNELS):
        rounded = pv[c].as_signed() >> cfg.attr_frac
        lo, hi = pspan.lo[c], pspan.hi[c]
        outs.append(Mux(rounded < lo, lo, Mux(rounded > hi, hi, rounded)))
    m.d.comb += [new.x.eq(px), new.y.eq(pspan.y), new.tag.eq(pspan.tag), new.z.eq(outs[0])]
    m.d.comb += [new.attr[a].eq(outs[1 + a]) for a in range(RASTER_ATTRS)]
    with m.If(taken):
        with m.If(skid_valid):
            m.d.sync += out.eq(skid)
        with m.Elif(en.emit):
            m.d.sync += out.eq(new)
        with m.Else():
            m.d.sync += frag_out.valid.eq(0)
    with m.Elif(en.emit):
        with m.If(~frag_out.valid):
            m.d.sync += [out.eq(new), frag_out.valid.eq(1)]
        with m.Else():
            m.d.sync += skid.eq(new)

    return (nxt_valid | active | clip_valid | m1_valid | m2_valid | pvalid | frag_out.valid
            | skid_valid)


class Rasterizer(wiring.Component):
    """Triangle set-up and scanline DDA walker: triangles in, the fragments
    the top-left rule gives them out, in order (triangle by triangle, rows
    top down, pixels left to right), one per cycle at most.

    Parameters (keyword-only; see :class:`hshade.formats.RasterConfig`)
    ----------
    width, height : the viewport, 1..1024 (default 64 x 64)
    tag_width : bits of the tag copied from a triangle to its fragments
    attr_frac : fractional bits of the interpolators (16)
    table_size, log_frac, mant_frac : the set-up dividers' precision

    Members
    -------
    i : In(stream.Signature(triangle_layout(cfg)))
        ``v[3]`` of ``x``, ``y`` (SCREEN, -2048..2047), ``z`` (SCREEN_DEPTH),
        ``attr[3]`` (ATTR); ``tag``.
    o : Out(stream.Signature(fragment_layout(cfg)))
        ``x`` (0..width-1), ``y`` (0..height-1), ``z``, ``attr[3]``, ``tag``.
    busy : Out(1)
        A triangle is in the set-up or being walked, or a fragment is on its
        way out.
    """
    def __init__(self, **params):
        self.cfg = cfg = RasterConfig(**params)
        #: A dict to fill, before elaboration, with the enable registers and
        #: the values they must hold (see :func:`walker_logic`), for tests.
        self.probes = None
        super().__init__({
            "i": In(stream.Signature(triangle_layout(cfg))),
            "o": Out(stream.Signature(fragment_layout(cfg))),
            "busy": Out(1),
        })

    #: Cycles from a triangle taken to its record ready for the walker.
    setup_latency = SETUP_LATENCY

    #: Cycles from a triangle taken by an idle rasterizer to its first
    #: fragment valid, when its first row has a pixel.
    latency = SETUP_LATENCY + WALKER_LATENCY

    #: Triangles are taken every ``RASTER_LANES`` cycles at most.
    initiation_interval = RASTER_LANES

    def elaborate(self, platform):
        m = Module()
        records = stream.Signature(record_layout(self.cfg)).create(path=("rec",))
        ready_next = Signal(name="rec_ready_next")
        setup_busy = setup_logic(m, self.cfg, self.i, records, platform=platform,
                                 ready_next=ready_next, probes=self.probes)
        walker_busy = walker_logic(m, self.cfg, records, self.o, ready_next=ready_next,
                                   probes=self.probes)
        m.d.comb += self.busy.eq(setup_busy | walker_busy)
        return m
