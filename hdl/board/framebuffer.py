"""The double-buffered frame buffer: the module's read-outs written into one
bank in the core clock domain, the other bank read out to the screen in the
pixel domain, the two swapped in vertical blanking.

::

    frame pixels ─► FrameWriter ─► Memory (FB_BANKS x FB_WIDTH x FB_HEIGHT, RGB565)
    (core domain)   (draw bank)       │ read port in the pixel domain
                                      ▼
                    VideoTimer ─► ScreenReader ─► (rgb, de, hsync, vsync) to the encoders

The block RAM is the clock-domain crossing of the pixels: one write port in
the core domain, one read port in the pixel domain (Amaranth's
``lib.memory`` ports each take their own domain). The swap crosses as a
request toggle and an acknowledge toggle, each through an
``FFSynchronizer`` (:class:`BankSwap`): the core asks only when its frame
is complete and writes nothing until the acknowledge comes back, and the
pixel side changes banks only on the first blank line, so the screen never
shows half a frame.
"""

from amaranth.hdl import Cat, Module, Mux, Signal
from amaranth.lib import cdc, data, stream, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from ...formats.board import FB_BANKS, FB_HEIGHT, FB_WIDTH, RGB565_BITS


__all__ = ["FB_PIXEL", "FB_WRITE", "bank_address", "rgb888_of", "FrameWriter", "BankSwap", "ScreenReader",
           "FrameBuffer"]

#: A frame buffer word: RGB565, red in the high bits (``hshade.formats.board.rgb565``).
FB_PIXEL = data.StructLayout({"b": RGB565_BITS[2], "g": RGB565_BITS[1], "r": RGB565_BITS[0]})

#: A pixel to write: its place in the frame and its colour, 8 bits a channel.
FB_WRITE = data.StructLayout({"x": 12, "y": 12, "rgb": data.ArrayLayout(8, 3)})

_BANK_WORDS = FB_WIDTH * FB_HEIGHT


def bank_address(bank, x, y):
    """The word of pixel (x, y) of ``bank``: banks one after the other, rows
    of FB_WIDTH words (320 = 256 + 64: the product is two shifts and an add)."""
    return bank * _BANK_WORDS + y * FB_WIDTH + x


def rgb888_of(word):
    """The 8-bit channels (red, green, blue) the screen shows for an
    FB_PIXEL ``word``: each channel's bits, then its top bits again below
    them (``hshade.formats.board.rgb565_to_888``)."""
    out = []
    for name, bits in zip(("r", "g", "b"), RGB565_BITS):
        value = getattr(word, name)
        out.append(Cat(value[2 * bits - 8:], value))
    return out


class FrameWriter(wiring.Component):
    """The module's frame pixels into the draw bank, one a cycle, never
    waiting (``i.ready`` is always high): a pixel outside the frame (the
    rows and columns of an edge tile beyond FB_WIDTH x FB_HEIGHT) is
    dropped.

    Members
    -------
    i : In(stream.Signature(FB_WRITE, always_ready=True))
    bank : In(1)
        The bank drawn into.
    busy : Out(1)
        A pixel is in the write register (not yet in the memory).
    """
    i: In(stream.Signature(FB_WRITE, always_ready=True))
    bank: In(1)
    busy: Out(1)

    def __init__(self, write_port):
        self._port = write_port
        super().__init__()

    def elaborate(self, platform):
        m = Module()
        port = self._port
        pixel = self.i.payload
        inside = (pixel.x < FB_WIDTH) & (pixel.y < FB_HEIGHT)
        # the address's multiply-add gets its own cycle: the write port's
        # address, data and enable are all registers
        addr = Signal.like(port.addr, name="write_addr")
        word = Signal(FB_PIXEL, name="write_word")
        en = Signal(name="write_en")
        m.d.sync += [addr.eq(bank_address(self.bank, pixel.x[:9], pixel.y[:8])),
                     word.r.eq(pixel.rgb[0][8 - RGB565_BITS[0]:]),
                     word.g.eq(pixel.rgb[1][8 - RGB565_BITS[1]:]),
                     word.b.eq(pixel.rgb[2][8 - RGB565_BITS[2]:]),
                     en.eq(self.i.valid & inside)]
        m.d.comb += [port.addr.eq(addr), port.data.eq(word), port.en.eq(en),
                     self.busy.eq(en)]
        return m


class BankSwap(wiring.Component):
    """The swap of the banks across the two clock domains.

    The core toggles its request (``request`` a one-cycle pulse); the pixel
    side, on ``vblank`` (the first blank line) with a request pending,
    changes the bank it shows and toggles its acknowledge; the core sees the
    acknowledge, two synchronizer stages later, and changes the bank it
    draws (``done`` pulses). The shown bank is always the other one from the
    drawn bank outside a swap.

    Members
    -------
    request : In(1)     (core) ask for a swap; held off until ``done``
    done : Out(1)       (core) pulse: the banks have changed
    pending : Out(1)    (core) a swap was asked for and is not done
    draw_bank : Out(1)  (core) the bank to draw into
    vblank : In(1)      (pixel) the first cycle of vertical blanking
    show_bank : Out(1)  (pixel) the bank on the screen
    """
    request: In(1)
    done: Out(1)
    pending: Out(1)
    draw_bank: Out(1, init=1)
    vblank: In(1)
    show_bank: Out(1)

    def elaborate(self, platform):
        m = Module()
        req, ack = Signal(name="swap_req"), Signal(name="swap_ack")
        req_in_pixel, ack_in_core = Signal(name="swap_req_pixel"), Signal(name="swap_ack_core")
        m.submodules.req_sync = cdc.FFSynchronizer(req, req_in_pixel, o_domain="pixel")
        m.submodules.ack_sync = cdc.FFSynchronizer(ack, ack_in_core, o_domain="sync")
        m.d.comb += self.pending.eq(req != ack_in_core)
        with m.If(self.request & ~self.pending):
            m.d.sync += req.eq(~req)
        # the pulse on the cycle the acknowledge arrives
        was_pending = Signal(name="swap_was_pending")
        m.d.sync += was_pending.eq(self.pending)
        m.d.comb += self.done.eq(was_pending & ~self.pending)
        with m.If(self.done):
            m.d.sync += self.draw_bank.eq(~self.draw_bank)
        with m.If(self.vblank & (req_in_pixel != ack)):
            m.d.pixel += [ack.eq(~ack), self.show_bank.eq(~self.show_bank)]
        return m


class ScreenReader(wiring.Component):
    """The shown bank, read in the pixel domain at the video timer's place,
    each frame buffer pixel shown as 2 x 2 screen pixels; the timer's
    data-enable and syncs delayed to line up with the colour.

    Members
    -------
    x, y : In(12)   the timer's place (``VideoTimer.x``, ``.y``), this cycle
    active, hsync, vsync : In(1)   the timer's, this cycle
    bank : In(1)    the bank shown
    rgb : Out(data.ArrayLayout(8, 3))   8-bit channels (``rgb565_to_888``)
    de, hs, vs : Out(1)   ``active``, ``hsync``, ``vsync`` of the same pixel
    """
    #: pixel cycles from the timer's place to ``rgb``: the address register,
    #: the memory's read register, and a register after the multiplexer of
    #: the frame buffer's 150 blocks (so the encoders start a cycle of their own)
    latency = 3

    x: In(12)
    y: In(12)
    active: In(1)
    hsync: In(1)
    vsync: In(1)
    bank: In(1)
    rgb: Out(data.ArrayLayout(8, 3))
    de: Out(1)
    hs: Out(1)
    vs: Out(1)

    def __init__(self, read_port):
        self._port = read_port
        super().__init__()

    def elaborate(self, platform):
        m = Module()
        port = self._port
        addr = Signal.like(port.addr, name="read_addr")
        # (blanking reads word 0: the timer's place there is outside every bank)
        m.d.pixel += addr.eq(Mux(self.active,
                                 bank_address(self.bank, self.x[1:10], self.y[1:9]), 0))
        m.d.comb += [port.addr.eq(addr), port.en.eq(1)]
        m.d.pixel += [self.rgb[i].eq(c) for i, c in enumerate(rgb888_of(FB_PIXEL(port.data)))]
        sync_in = [self.active, self.hsync, self.vsync]
        for stage in range(self.latency):
            delayed = [Signal(init=s.init, name=f"{n}_d{stage}")
                       for s, n in zip(sync_in, ("de", "hs", "vs"))]
            m.d.pixel += [d.eq(s) for d, s in zip(delayed, sync_in)]
            sync_in = delayed
        m.d.comb += [self.de.eq(sync_in[0]), self.hs.eq(sync_in[1]), self.vs.eq(sync_in[2])]
        return m


class FrameBuffer(wiring.Component):
    """:data:`FB_BANKS` banks of FB_WIDTH x FB_HEIGHT RGB565 words in block
    RAM, with the writer, the swap and the screen reader.

    Members
    -------
    i : In(stream.Signature(FB_WRITE, always_ready=True))   (core) pixels drawn
    swap : In(1)          (core) the frame is complete: show it at the next blank
    swap_pending : Out(1) (core) asked and not yet done: draw nothing
    swapped : Out(1)      (core) pulse: a frame went on the screen
    busy : Out(1)         (core) a pixel is still on its way into the memory
    x, y, active, hsync, vsync : In   (pixel) the video timer's
    vblank : In(1)        (pixel) the first blank line
    rgb, de, hs, vs : Out (pixel) what goes to the encoders, ScreenReader.latency later
    """
    i: In(stream.Signature(FB_WRITE, always_ready=True))
    swap: In(1)
    swap_pending: Out(1)
    swapped: Out(1)
    busy: Out(1)
    x: In(12)
    y: In(12)
    active: In(1)
    hsync: In(1)
    vsync: In(1)
    vblank: In(1)
    rgb: Out(data.ArrayLayout(8, 3))
    de: Out(1)
    hs: Out(1)
    vs: Out(1)

    #: words in all: every bank
    depth = FB_BANKS * _BANK_WORDS

    def elaborate(self, platform):
        m = Module()
        m.submodules.memory = memory = Memory(shape=FB_PIXEL, depth=self.depth, init=[])
        write = memory.write_port(domain="sync")
        read = memory.read_port(domain="pixel", transparent_for=())
        m.submodules.writer = writer = FrameWriter(write)
        m.submodules.swapper = swapper = BankSwap()
        m.submodules.reader = reader = ScreenReader(read)
        wiring.connect(m, wiring.flipped(self.i), writer.i)
        m.d.comb += [writer.bank.eq(swapper.draw_bank),
                     swapper.request.eq(self.swap),
                     self.swap_pending.eq(swapper.pending),
                     self.swapped.eq(swapper.done),
                     self.busy.eq(writer.busy),
                     swapper.vblank.eq(self.vblank),
                     reader.bank.eq(swapper.show_bank)]
        for name in ("x", "y", "active", "hsync", "vsync"):
            m.d.comb += getattr(reader, name).eq(getattr(self, name))
        for name in ("rgb", "de", "hs", "vs"):
            m.d.comb += getattr(self, name).eq(getattr(reader, name))
        return m
