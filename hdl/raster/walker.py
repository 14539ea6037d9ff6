"""The span walker: set-up records in, fragments out, one per cycle.

The walker takes a record (:mod:`.records`, from :mod:`.setup`),
walks its rows by DDA and each row's span pixel by pixel, and emits a
fragment (x, y, z, attr[3], tag) per cycle while the consumer takes them. Its
model twin is :mod:`hshade.model.walker`.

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

from amaranth.hdl import Module, Signal, Mux, Const
from amaranth.lib import wiring, stream
from amaranth.lib.wiring import In, Out

from ...formats import RASTER_ATTRS, RASTER_CHANNELS
from ..pipeline import load_ahead, payload_register
from ..arith import groups, mul_terms, sum_mod
from .records import edge_layout, fragment_layout, record_layout, span_layout


__all__ = ["WALKER_STEPS", "WALKER_LATENCY", "SpanWalker"]

#: The walker's steps, a cycle each, in the order a record passes them
#: (this module's docstring describes each).
WALKER_STEPS = ("record", "row", "clip", "multiply", "start", "pixel", "output")

#: Cycles from a record offered to an idle walker to its first fragment
#: valid, when its first row has a pixel: a cycle a step
#: (tests/test_raster.py measures it).
WALKER_LATENCY = len(WALKER_STEPS)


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

    Every step's *free* depends on registered state only (the output's skid
    register, the pixel step's last-pixel flag, the steps' valid bits): no
    combinational path runs from ``o.ready`` or from ``i`` to ``o``.

    Parameters
    ----------
    cfg : RasterConfig

    Members
    -------
    i : In(stream.Signature(record_layout(cfg)))
    o : Out(stream.Signature(fragment_layout(cfg)))
    i_ready_next : Out(1)
        ``i.ready``'s value on the next cycle, from this cycle's state (the
        set-up's lanes load their enable with it:
        :class:`~hshade.hdl.setup.TriangleSetup`'s ``ready_ahead``).
    busy : Out(1)
        A record is being walked or a fragment is on its way.
    """
    def __init__(self, cfg):
        self.cfg = cfg
        super().__init__({
            "i": In(stream.Signature(record_layout(cfg))),
            "o": Out(stream.Signature(fragment_layout(cfg))),
            "i_ready_next": Out(1),
            "busy": Out(1),
        })

    latency = WALKER_LATENCY

    def elaborate(self, platform):
        m = Module()
        r = _walker_registers(self.cfg)
        now, en = _handshakes(m, r, self.i, self.o, self.i_ready_next, platform)
        _record_step(m, r, self.i)
        _row_step(m, r, now, en)
        _clip_step(m, self.cfg, r, en)
        _multiply_start_steps(m, self.cfg, r, en)
        _pixel_step(m, self.cfg, r, en)
        _output_step(m, self.cfg, r, en, self.o)
        m.d.comb += self.busy.eq(r.nxt_valid | r.active | r.clip_valid | r.m1_valid
                                 | r.m2_valid | r.pvalid | self.o.valid | r.skid_valid)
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
        self.load = (~active | (self.row_go & last_row)) & nxt_valid


#: The frees that are also registers, for the data registers' enables.
_ENABLES = ("emit", "pix_take", "m2_free", "clip_free", "row_go", "fill")


#: Their values on the reset state (an idle walker: every step free, none
#: going, the pixel step not emitting).
_RESET_ENABLES = {"emit": 0, "pix_take": 1, "m2_free": 1, "clip_free": 1, "row_go": 0, "fill": 1}


#: The control registers (valid bits and the flags the frees read): the
#: only registers of the walker with a reset, by namespace name and net name.
_CONTROL = {"nxt_valid": "next_valid", "active": "row_active", "last_row": "row_last",
            "clip_valid": "clip_valid", "clip_has": "clip_has", "m1_valid": "mul_valid",
            "m2_valid": "start_valid", "pvalid": "pix_valid", "plast": "pix_last",
            "skid_valid": "out_skid_valid"}


def _walker_registers(cfg):
    """The registers of each step. Payloads have no reset (see
    :class:`~hshade.hdl.pipeline.Stage`); only :data:`_CONTROL` do."""
    k, span = cfg.interp.width, span_layout(cfg)

    def data(shape, name):
        return Signal(shape, name=name, reset_less=True)
    r = SimpleNamespace(**{key: Signal(name=name) for key, name in _CONTROL.items()})
    r.nxt = data(record_layout(cfg), "next_rec")
    r.y = data(cfg.row_width, "row_y")
    r.switch = Signal(name="row_switch")             # y + 1 == y_switch
    r.cur = data(record_layout(cfg), "row_rec")      # the record's constants
    edge = edge_layout(cfg)
    r.long, r.short = data(edge, "row_long"), data(edge, "row_short")
    r.v0 = [data(k, f"row_v{c}") for c in range(RASTER_CHANNELS)]
    r.has = Signal(name="clip_row_has")              # the row being clipped has a pixel
    r.cs, r.m1, r.m2 = data(span, "clip_span"), data(span, "mul_span"), data(span, "start_span")
    r.m1_free = Signal(init=1, name="mul_free")
    # xs * dx, a multiplier in logic: partial sums of up to 4 partial
    # products at the multiply step, their sum with the column-0 value at the
    # start step
    n_parts = len(groups(list(range(cfg.x_width)), 4))
    r.m2_parts = [[data(k, f"start_part{c}_{j}") for j in range(n_parts)]
                  for c in range(RASTER_CHANNELS)]
    r.px = data(cfg.x_width, "pix_x")
    r.pspan = data(span, "pix_span")                 # y, xe and constants
    r.pv = [data(k, f"pix_v{c}") for c in range(RASTER_CHANNELS)]
    r.skid = data(fragment_layout(cfg), "out_skid")
    return r


def _control(r, **next_values):
    """:class:`_WalkerControl` of the registers ``r``, with some of them
    replaced by ``next_values``."""
    return _WalkerControl(**{name: next_values.get(name, getattr(r, name))
                             for name in (*_CONTROL, "m1_free")})


def _handshakes(m, r, rec_in, frag_out, ready_next, platform):
    """The control registers' next values (they are loaded here and nowhere
    else), ``rec_in.ready`` and ``ready_next``. Returns the frees of the
    present state and the enable registers.

    The control logic reads the frees computed from the control registers.
    The data registers' enables are registers of their own, loaded with
    the same frees of the control registers' next values, so they equal the
    computed frees on every cycle: the nets that fan out to hundreds of
    clock enables start at a flip-flop and carry no control path (the
    chains from the output back through those nets set the clock,
    docs/raster.md)."""
    now = _control(r)
    taken = frag_out.valid & frag_out.ready
    nxt = dict(
        pvalid=Mux(now.pix_take, r.m2_valid, r.pvalid),
        skid_valid=~taken & (r.skid_valid | (now.emit & frag_out.valid)),
        plast=Mux(now.pix_take, r.m2.xs + 1 == r.m2.xe,
                  Mux(now.emit, r.px + 2 == r.pspan.xe, r.plast)),
        m2_valid=Mux(now.m2_free, r.m1_valid, r.m2_valid),
        m1_valid=Mux(r.m1_free, r.clip_valid & r.clip_has, r.m1_valid),
        clip_valid=Mux(now.clip_free, now.row_go, r.clip_valid),
        clip_has=Mux(now.clip_free, r.has, r.clip_has),
        active=Mux(now.load, 1, Mux(now.row_go & r.last_row, 0, r.active)),
        last_row=Mux(now.load, r.nxt.y_start + 1 == r.nxt.y_end,
                     Mux(now.row_go, r.y + 2 == r.cur.y_end, r.last_row)),
        nxt_valid=Mux(rec_in.valid & ~r.nxt_valid, 1, Mux(now.load, 0, r.nxt_valid)),
    )
    m.d.sync += [getattr(r, name).eq(value) for name, value in nxt.items()]
    # (mul_free, read by the control logic too, cuts the chain of frees
    # from the output back to the row step in two)
    m1_free_next = _m1_free(nxt["m1_valid"], nxt["m2_valid"], nxt["pvalid"],
                            nxt["skid_valid"], nxt["plast"])
    load_ahead(m, r.m1_free, m1_free_next,
               _m1_free(r.m1_valid, r.m2_valid, r.pvalid, r.skid_valid, r.plast),
               platform=platform)
    ahead = _control(r, m1_free=m1_free_next, **nxt)
    en = SimpleNamespace(**{
        name: load_ahead(m, Signal(init=_RESET_ENABLES[name], name=f"en_{name}"),
                         getattr(ahead, name), getattr(now, name), platform=platform)
        for name in _ENABLES})
    m.d.comb += [rec_in.ready.eq(~r.nxt_valid), ready_next.eq(~nxt["nxt_valid"])]
    return now, en


def _record_step(m, r, rec_in):
    """0: the next record, taken while the buffer is empty."""
    with m.If(rec_in.valid & ~r.nxt_valid):
        m.d.sync += r.nxt.eq(rec_in.payload)


def _row_step(m, r, now, en):
    """1: the row: the edges' DDA, the channels' column-0 values. The row's
    data registers (the record, the edges, the column-0 values) load on
    ``fill``, which is also high while the walker is idle with no record
    waiting, when nothing reads them."""
    nxt, cur = r.nxt, r.cur
    with m.If(now.load):
        m.d.sync += [r.y.eq(nxt.y_start), r.switch.eq(nxt.y_start + 1 == nxt.y_switch)]
    with m.Elif(now.row_go):
        m.d.sync += [r.y.eq(r.y + 1), r.switch.eq(r.y + 2 == cur.y_switch)]
    with m.If(en.fill):
        m.d.sync += [
            cur.eq(nxt), r.long.eq(nxt.edge[0]),
            r.short.eq(Mux(nxt.y_start < nxt.y_switch, nxt.edge[1].as_value(),
                           nxt.edge[2].as_value())),
        ] + [r.v0[c].eq(nxt.chan[c].start) for c in range(RASTER_CHANNELS)]
    with m.Elif(en.row_go):
        _step(m, r.long, r.long)
        with m.If(r.switch):
            m.d.sync += r.short.eq(cur.edge[2])
        with m.Else():
            _step(m, r.short, r.short)
        m.d.sync += [r.v0[c].eq(r.v0[c] + cur.chan[c].dy) for c in range(RASTER_CHANNELS)]


def _clip_step(m, cfg, r, en):
    """2: the row's span, clipped to the viewport, and whether it has a
    pixel (an empty row is dropped here)."""
    cur = r.cur
    edge = edge_layout(cfg)
    left = edge(Mux(cur.left_long, r.long.as_value(), r.short.as_value()))
    right = edge(Mux(cur.left_long, r.short.as_value(), r.long.as_value()))

    def clip(x):
        return Mux(x < 0, 0, Mux(x > cfg.width, cfg.width, x))[:cfg.column_width]
    # xs < xe, from the unclipped columns (three compares side by side)
    m.d.comb += r.has.eq((left.x < right.x) & (right.x > 0) & (left.x < cfg.width))
    cs = r.cs
    with m.If(en.clip_free):
        m.d.sync += [
            cs.y.eq(r.y), cs.xs.eq(clip(left.x)), cs.xe.eq(clip(right.x)), cs.tag.eq(cur.tag),
        ] + [cs.v[c].eq(r.v0[c]) for c in range(RASTER_CHANNELS)] + [
            cs[f][c].eq(cur.chan[c][f]) for f in ("dx", "lo", "hi")
            for c in range(RASTER_CHANNELS)]


def _multiply_start_steps(m, cfg, r, en):
    """3, 4: the span waits a step for the multiply step's free; the start
    step holds the partial sums of ``xs * dx`` (modulo 2^interp.width), in
    groups of four partial products."""
    k = cfg.interp.width
    with m.If(r.m1_free):
        m.d.sync += r.m1.eq(r.cs)
    with m.If(en.m2_free):
        m.d.sync += r.m2.eq(r.m1)
        for c in range(RASTER_CHANNELS):
            terms = mul_terms(r.m1.xs, r.m1.dx[c], k, a_signed=False)
            m.d.sync += [part.eq(sum_mod(grp, k))
                         for part, grp in zip(r.m2_parts[c], groups(terms, 4))]


def _pixel_step(m, cfg, r, en):
    """5: the span's start values (the column-0 value plus the partial
    sums), then one pixel per emitted fragment: x steps, each channel adds
    ``dx``. ``pix_v`` holds the value plus half an output LSB, so that
    rounding is a shift."""
    k = cfg.interp.width
    with m.If(en.pix_take):
        m.d.sync += [r.px.eq(r.m2.xs), r.pspan.eq(r.m2)]
        half = Const(1 << (cfg.attr_frac - 1), k)
        m.d.sync += [r.pv[c].eq(sum_mod([r.m2.v[c], half] + r.m2_parts[c], k))
                     for c in range(RASTER_CHANNELS)]
    with m.Elif(en.emit):
        m.d.sync += r.px.eq(r.px + 1)
        m.d.sync += [r.pv[c].eq(r.pv[c] + r.pspan.dx[c]) for c in range(RASTER_CHANNELS)]


def _output_step(m, cfg, r, en, frag_out):
    """6: the fragment, its values rounded half up and clamped to the
    vertices' range, into the output register, or into the skid register
    while the output waits (so the pixel step's enable does not depend on
    ``frag_out.ready``)."""
    new = Signal(fragment_layout(cfg), name="out_new")
    out = payload_register(m, frag_out.payload, name="out")
    outs = []
    for c in range(RASTER_CHANNELS):
        rounded = r.pv[c].as_signed() >> cfg.attr_frac
        lo, hi = r.pspan.lo[c], r.pspan.hi[c]
        outs.append(Mux(rounded < lo, lo, Mux(rounded > hi, hi, rounded)))
    m.d.comb += [new.x.eq(r.px), new.y.eq(r.pspan.y), new.tag.eq(r.pspan.tag),
                 new.z.eq(outs[0])]
    m.d.comb += [new.attr[a].eq(outs[1 + a]) for a in range(RASTER_ATTRS)]
    with m.If(frag_out.valid & frag_out.ready):
        with m.If(r.skid_valid):
            m.d.sync += out.eq(r.skid)
        with m.Elif(en.emit):
            m.d.sync += out.eq(new)
        with m.Else():
            m.d.sync += frag_out.valid.eq(0)
    with m.Elif(en.emit):
        with m.If(~frag_out.valid):
            m.d.sync += [out.eq(new), frag_out.valid.eq(1)]
        with m.Else():
            m.d.sync += r.skid.eq(new)
