"""The board's DVI output: the video timing, the TMDS encoder and the
serializer that sends its symbols on the HDMI connector's pairs.

::

    VideoTimer ─ x, y, active, hsync, vsync ─► (pixel data) ─► TmdsEncoder ×3 ─► TmdsSerializer
    ("pixel" domain)                                            (symbol, 10 bits)  ("pixel" → "tmds")

The timer and the encoders run in the pixel domain (25 MHz); the
serializer takes each pixel's three symbols into the "tmds" domain
(125 MHz, two bits a cycle on DDR buffers, 250 Mbit/s a pair), whose
shift logic is :class:`TmdsShifter`. On the blue channel (0) the control
bits are ``C0 = HSYNC`` and ``C1 = VSYNC``; green (1) and red (2) send
``C0 = C1 = 0`` (DVI uses no other control bits).

The encoder follows the DVI 1.0 specification's encoding algorithm; the
host's decoder (:mod:`hshade.sim.board.tmds`) is written separately from
the specification's decoding rule and checks it.
"""

from dataclasses import fields

from amaranth.hdl import Cat, Const, DomainRenamer, Module, Mux, Signal, signed
from amaranth.lib import io, wiring
from amaranth.lib.data import ArrayLayout
from amaranth.lib.wiring import In, Out

from ...formats.board import TMDS_CONTROL, VGA_640X480, VideoTiming


__all__ = ["SYMBOL_BITS", "CLOCK_SYMBOL", "check_timing", "VideoTimer", "TmdsEncoder",
           "TmdsShifter", "TmdsSerializer"]

#: Bits of a TMDS symbol; the bit clock is this many times the pixel clock.
SYMBOL_BITS = 10

#: What the clock pair sends every pixel, LSB first: five ones, five zeros,
#: one period of the pixel clock (its rising edge where the symbol starts).
CLOCK_SYMBOL = 0b0000011111

#: Data channels (blue, green, red: the order of the connector's ``d`` pairs).
CHANNELS = 3

# the fields of VideoTiming that count pixels or lines, and the least each may be
_TIMING_MINIMUM = {"h_active": 1, "h_front": 0, "h_sync": 1, "h_back": 0,
                   "v_active": 1, "v_front": 0, "v_sync": 1, "v_back": 0}


def check_timing(timing):
    """Raise unless ``timing`` is a :class:`VideoTiming` a timer can count:
    each active area and sync at least one (so a frame has a blank line,
    where the frame buffers swap), porches not negative, sync level 0 or 1."""
    if not isinstance(timing, VideoTiming):
        raise TypeError(f"timing must be a VideoTiming, not {timing!r}")
    for field in fields(VideoTiming):
        value = getattr(timing, field.name)
        if isinstance(value, bool) or not isinstance(value, int):
            raise TypeError(f"timing.{field.name} must be an integer, not {value!r}")
        least = _TIMING_MINIMUM.get(field.name)
        if least is not None and value < least:
            raise ValueError(f"timing.{field.name} must be at least {least}, not {value}")
    if timing.sync_active not in (0, 1):
        raise ValueError(f"timing.sync_active must be 0 or 1, not {timing.sync_active}")


class VideoTimer(wiring.Component):
    """The pixel and line counters of a video mode, and the levels the
    screen sees: data enable and both syncs.

    Written for ``sync``; the board places it in its pixel domain with
    ``DomainRenamer("pixel")``. ``x`` and ``y`` are registers (both 0 after
    reset, a frame's first pixel); every other member is combinational from
    them, so on every cycle all members describe the same pixel ``(x, y)``.
    A pixel source that takes ``L`` cycles from ``(x, y)`` to its colour
    must delay ``active``, ``hsync`` and ``vsync`` by the same ``L`` (the
    encoders then keep them together, since they register data and
    control alike).

    Parameters
    ----------
    timing : VideoTiming (keyword-only)
        The mode (:data:`~hshade.formats.board.VGA_640X480` by default).

    Members
    -------
    x : Out(range(timing.h_total))
        The pixel of the line, 0 at the first active pixel.
    y : Out(range(timing.v_total))
        The line, 0 at the first active line; it steps where ``x`` wraps.
    active : Out(1)
        ``x < h_active`` and ``y < v_active`` (DVI's data enable).
    hsync : Out(1)
        The level on the wire: ``sync_active`` for ``x`` in
        ``[h_sync_start, h_sync_start + h_sync)``, else its inverse.
    vsync : Out(1)
        The same for lines ``[v_sync_start, v_sync_start + v_sync)``,
        whatever ``x``: it changes where ``y`` does, at ``x == 0``, as in
        the VESA timing.
    frame_start : Out(1)
        ``(x, y) == (0, 0)``.
    vblank_start : Out(1)
        ``x == 0`` and ``y == v_active``: the first pixel of the first
        blank line, where the board swaps its frame buffers.
    """
    def __init__(self, *, timing=VGA_640X480):
        check_timing(timing)
        self.timing = timing
        super().__init__({
            "x": Out(range(timing.h_total)),
            "y": Out(range(timing.v_total)),
            "active": Out(1),
            "hsync": Out(1),
            "vsync": Out(1),
            "frame_start": Out(1),
            "vblank_start": Out(1),
        })

    def elaborate(self, platform):
        m = Module()
        t = self.timing
        x, y = self.x, self.y
        line_end = x == t.h_total - 1
        m.d.sync += x.eq(Mux(line_end, 0, x + 1))
        with m.If(line_end):
            m.d.sync += y.eq(Mux(y == t.v_total - 1, 0, y + 1))

        in_hsync = (x >= t.h_sync_start) & (x < t.h_sync_start + t.h_sync)
        in_vsync = (y >= t.v_sync_start) & (y < t.v_sync_start + t.v_sync)
        # the polarity is the mode's, known when elaborating: no gate for it
        m.d.comb += [
            self.active.eq((x < t.h_active) & (y < t.v_active)),
            self.hsync.eq(in_hsync if t.sync_active else ~in_hsync),
            self.vsync.eq(in_vsync if t.sync_active else ~in_vsync),
            self.frame_start.eq((x == 0) & (y == 0)),
            self.vblank_start.eq((x == 0) & (y == t.v_active)),
        ]
        return m


class TmdsEncoder(wiring.Component):
    """DVI 1.0's TMDS encoder: a byte or two control bits to a 10-bit
    symbol, with the running disparity kept DC-balanced.

    While ``de`` is high the byte goes through the specification's two
    stages: the transition-minimizing stage (an XOR chain, or an XNOR
    chain when the byte has more than four ones, or four and bit 0 clear;
    bit 8 is 1 for XOR), which leaves at most three transitions in bits
    0..7; then the balancing stage, which sends those bits inverted (bit 9
    set) or not so that the running disparity (ones minus zeros sent since
    the last control period) moves toward zero; it stays in -8..8. While
    ``de`` is low the symbol is ``TMDS_CONTROL[c]`` and the disparity
    returns to 0, as the specification says.

    Members
    -------
    data : In(8)
    c : In(2)
        ``C0`` (bit 0) and ``C1`` (bit 1), sent while ``de`` is low.
    de : In(1)
        Data enable.
    symbol : Out(10)
        A register: the encoding of the inputs of the cycle before
        (:attr:`latency`); bit 0 is sent first.
    """
    data: In(8)
    c: In(2)
    de: In(1)
    symbol: Out(SYMBOL_BITS)

    #: Cycles from the inputs to their symbol.
    latency = 1

    def elaborate(self, platform):
        m = Module()
        d = self.data
        ones = Signal(range(9), name="data_ones")
        m.d.comb += ones.eq(sum(d[i] for i in range(8)))
        xnor = Signal(name="use_xnor")
        m.d.comb += xnor.eq((ones > 4) | ((ones == 4) & ~d[0]))
        # stage 1: q_m[i] = q_m[i-1] XOR d[i], inverted for XNOR
        chain = [d[0]]
        for i in range(1, 8):
            chain.append(chain[-1] ^ d[i] ^ xnor)
        q_m = Signal(9, name="q_m")
        m.d.comb += q_m.eq(Cat(*chain, ~xnor))
        low, q8 = q_m[:8], q_m[8]

        # stage 2: the word's ones minus zeros, and the running disparity
        # (both even; the disparity never leaves -8..8, so 5 signed bits hold it)
        balance = Signal(signed(5), name="q_m_balance")
        m.d.comb += balance.eq(2 * sum(low[i] for i in range(8)) - 8)
        disparity = Signal(signed(5), name="disparity")

        with m.If(~self.de):
            control = Mux(self.c[1], Mux(self.c[0], TMDS_CONTROL[3], TMDS_CONTROL[2]),
                          Mux(self.c[0], TMDS_CONTROL[1], TMDS_CONTROL[0]))
            m.d.sync += [self.symbol.eq(control), disparity.eq(0)]
        with m.Elif((disparity == 0) | (balance == 0)):
            # no preference: bit 9 says whether bits 0..7 are inverted, and
            # they are exactly when bit 8 is 0 (so bits 8, 9 differ)
            m.d.sync += [self.symbol.eq(Cat(Mux(q8, low, ~low), q8, ~q8)),
                         disparity.eq(disparity + Mux(q8, balance, -balance))]
        with m.Elif(disparity[-1] == balance[-1]):
            # both nonzero with one sign: the word would add to the excess
            m.d.sync += [self.symbol.eq(Cat(~low, q8, Const(1))),
                         disparity.eq(disparity + 2 * q8 - balance)]
        with m.Else():
            m.d.sync += [self.symbol.eq(Cat(low, q8, Const(0))),
                         disparity.eq(disparity - 2 * ~q8 + balance)]
        return m


class TmdsShifter(wiring.Component):
    """Symbols to two bits a cycle: ``lanes`` 10-bit shift registers that
    load together every 5 cycles and send bits 0 and 1, then 2 and 3, ...
    (least significant first).

    Written for ``sync``; :class:`TmdsSerializer` places it in its fast
    domain. A free-running counter loads ``i`` on the cycle ``load`` is
    high, so ``i`` must hold each symbol for the 5 cycles around that one
    (the serializer's pixel-domain register does).

    Parameters
    ----------
    lanes : int (keyword-only)
        Shift registers (4: three data channels and the clock).

    Members
    -------
    i : In(ArrayLayout(10, lanes))
        The next symbol of each lane.
    o0 : Out(lanes)
        Each lane's bit for the first half of the cycle (a DDR buffer's
        ``o[0]``, sent on the rising edge).
    o1 : Out(lanes)
        Each lane's bit for the second half (``o[1]``).
    load : Out(1)
        ``i`` is taken on this cycle's clock edge; the cycle after it
        shows bits 0 and 1 of what was taken.
    """
    def __init__(self, *, lanes=CHANNELS + 1):
        if isinstance(lanes, bool) or not isinstance(lanes, int) or lanes < 1:
            raise ValueError(f"lanes must be a positive integer, not {lanes!r}")
        self.lanes = lanes
        super().__init__({
            "i": In(ArrayLayout(SYMBOL_BITS, lanes)),
            "o0": Out(lanes),
            "o1": Out(lanes),
            "load": Out(1),
        })

    #: Cycles a symbol takes (two bits each).
    cycles_per_symbol = SYMBOL_BITS // 2

    def elaborate(self, platform):
        m = Module()
        phase = Signal(range(self.cycles_per_symbol), name="phase")
        last = phase == self.cycles_per_symbol - 1
        m.d.sync += phase.eq(Mux(last, 0, phase + 1))
        m.d.comb += self.load.eq(last)
        for lane in range(self.lanes):
            # data: no reset (the first symbol after reset is arbitrary)
            shift = Signal(SYMBOL_BITS, name=f"shift{lane}", reset_less=True)
            m.d.sync += shift.eq(Mux(last, self.i[lane], shift >> 2))
            m.d.comb += [self.o0[lane].eq(shift[0]), self.o1[lane].eq(shift[1])]
        return m


class TmdsSerializer(wiring.Component):
    """The three channels' symbols and the pixel clock on the HDMI
    connector's pairs, through the FPGA's DDR output buffers (hardware
    only: it needs a platform with :class:`amaranth.lib.io.DDRBuffer`, the
    ECP5's; the board's Verilator model stops at the symbols, and the
    shift logic is simulated as :class:`TmdsShifter`).

    ``symbols`` is registered in the pixel domain; the fast domain's
    shifter loads that register once every 5 of its cycles, counted by
    itself. This crossing is safe without a synchronizer because both
    clocks are outputs of one PLL, the fast one exactly 5 times the pixel
    one with their edges aligned: the path from the pixel register to the
    shift registers is a synchronous path between related clocks, which
    static timing checks against the nearest pair of edges (one fast
    period); the register holds each symbol for 5 fast cycles, and the
    counter loads exactly once in those 5, so every symbol is sent once and
    whole. Where in the 5 the load falls is fixed from reset and only
    delays all four pairs alike, which the monitor does not see.

    Parameters (keyword-only)
    ----------
    data_port : io.PortLike of 3 (differential pairs, 0 blue, 1 green, 2 red)
    clock_port : io.PortLike of 1
        The board top passes ``platform.request("hdmi", 0, dir="-")``'s
        ``d`` and ``clk``.
    pixel_domain, tmds_domain : str
        The pixel clock's domain and the 5 times faster one
        (``"pixel"``, ``"tmds"``).

    Members
    -------
    symbols : In(ArrayLayout(10, 3))
        The pixel domain's symbols (:class:`TmdsEncoder`'s), blue first.
    """
    def __init__(self, *, data_port, clock_port, pixel_domain="pixel", tmds_domain="tmds"):
        for name, port, width in (("data_port", data_port, CHANNELS), ("clock_port", clock_port, 1)):
            if not isinstance(port, io.PortLike):
                raise TypeError(f"{name} must be an io.PortLike, not {port!r}")
            if len(port) != width:
                raise ValueError(f"{name} must have {width} pins, not {len(port)}")
        for name, domain in (("pixel_domain", pixel_domain), ("tmds_domain", tmds_domain)):
            if not isinstance(domain, str):
                raise TypeError(f"{name} must be a domain name, not {domain!r}")
        self.data_port, self.clock_port = data_port, clock_port
        self.pixel_domain, self.tmds_domain = pixel_domain, tmds_domain
        super().__init__({"symbols": In(ArrayLayout(SYMBOL_BITS, CHANNELS))})

    #: Pixel cycles from ``symbols`` to the register the fast domain loads.
    pixel_latency = 1

    def elaborate(self, platform):
        m = Module()
        held = Signal(ArrayLayout(SYMBOL_BITS, CHANNELS), name="symbols_held", reset_less=True)
        m.d[self.pixel_domain] += held.eq(self.symbols)
        m.submodules.shifter = shifter = DomainRenamer(self.tmds_domain)(TmdsShifter())
        for lane in range(CHANNELS):
            m.d.comb += shifter.i[lane].eq(held[lane])
        m.d.comb += shifter.i[CHANNELS].eq(CLOCK_SYMBOL)

        m.submodules.data_ddr = data_ddr = io.DDRBuffer("o", self.data_port,
                                                        o_domain=self.tmds_domain)
        m.submodules.clock_ddr = clock_ddr = io.DDRBuffer("o", self.clock_port,
                                                          o_domain=self.tmds_domain)
        m.d.comb += [
            data_ddr.o[0].eq(shifter.o0[:CHANNELS]),
            data_ddr.o[1].eq(shifter.o1[:CHANNELS]),
            clock_ddr.o[0].eq(shifter.o0[CHANNELS]),
            clock_ddr.o[1].eq(shifter.o1[CHANNELS]),
        ]
        return m
