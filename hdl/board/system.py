"""The board system without its board: everything between the serial pins and
the TMDS symbols, in two clock domains (``sync``, the core's, and
``pixel``), so that the same design is built for the ULX3S
(:mod:`hshade.hdl.board.ulx3s` adds the PLL and the serializer) and
simulated whole (``hshade board sim``).

::

    uart_rx ─► UartRx ─┐                  ┌─► STATUS request ─► PacketSender ─► UartTx ─► uart_tx
    ROM ──► RomFeeder ─┴► PacketReceiver ─┴► PacketRing ─► CommandPlayer ─► AxiStreamShader
                                            (a SkidBuffer after the ring and before the module)
                                                                │ SHOW          │ frame pixels
                                                                ▼               ▼
                          VideoTimer ──────────────────────► FrameBuffer (2 banks, RGB565)
                          (pixel domain)                         │
                                                                 ▼
                                                    3 x TmdsEncoder ─► tmds symbols
"""

from amaranth.hdl import Cat, DomainRenamer, Module, Signal
from amaranth.lib import data, wiring
from amaranth.lib.wiring import In, Out

from ...formats import ShaderConfig
from ...formats.board import UART_DIVISOR, VGA_640X480
from ..axis import AxiStreamShader, axis_port
from ..shader import FRAME_OUT_LAYOUT
from ..skid import SkidBuffer
from .framebuffer import FrameBuffer
from .link import ENTRY_LAYOUT, PacketReceiver, PacketRing, PacketSender
from .player import COMMAND_WORD, CommandPlayer, RomFeeder
from .uart import UartRx, UartTx, check_divisor
from .video import TmdsEncoder, VideoTimer, check_timing


__all__ = ["RING_DEPTH", "BoardSystem"]

#: Entries of the input ring: 8 KiB of command words, more than the serial
#: line brings while a swap waits a whole video frame (16.7 ms, 3.3 KB).
RING_DEPTH = 2048


class BoardSystem(wiring.Component):
    """The shading module between a serial line and a screen.

    Parameters (keyword-only)
    ----------
    cfg : ShaderConfig, or None for the default build
    rom : bytes or None
        A frame's packets, played at reset (the built-in picture).
    divisor : core clocks per serial bit (default: 2 Mbaud at 50 MHz)
    timing : the video mode (default 640 x 480 at 60 Hz)

    Members
    -------
    uart_rx : In(1)     the serial line from the host (asynchronous)
    uart_tx : Out(1)    the serial line to the host
    tmds : Out(data.ArrayLayout(10, 3))   (pixel domain) the symbols of blue,
        green and red, each pixel clock, LSB first on the wire
    frames : Out(32)    frames shown
    leds : Out(8)       frames shown (low 6 bits), a bad packet seen, a byte lost
    """
    uart_rx: In(1, init=1)
    uart_tx: Out(1, init=1)
    tmds: Out(data.ArrayLayout(10, 3))
    frames: Out(32)
    leds: Out(8)

    def __init__(self, *, cfg=None, rom=None, divisor=UART_DIVISOR, timing=VGA_640X480):
        self.cfg = ShaderConfig.make(cfg)
        check_divisor(divisor)
        check_timing(timing)
        if rom is not None and (not isinstance(rom, (bytes, bytearray)) or not rom):
            raise TypeError(f"rom must be non-empty bytes or None, not {type(rom).__name__}")
        self.rom, self.divisor, self.timing = rom, divisor, timing
        super().__init__()

    def elaborate(self, platform):
        m = Module()
        m.submodules.rx = rx = UartRx(divisor=self.divisor)
        m.submodules.receiver = receiver = PacketReceiver()
        m.submodules.ring = ring = PacketRing(depth=RING_DEPTH)
        m.submodules.player = player = CommandPlayer()
        m.submodules.core = core = AxiStreamShader(self.cfg, tdata_width=FRAME_OUT_LAYOUT.size)
        m.submodules.framebuffer = fb = FrameBuffer()
        m.d.comb += rx.rx.eq(self.uart_rx)
        lost_to_rom = self._input(m, rx, receiver, ring)
        wiring.connect(m, receiver.w, ring.w)
        m.d.comb += [ring.commit.eq(receiver.commit), ring.rollback.eq(receiver.rollback)]
        # the ring's block RAM output leaves through a register slice: its
        # clock-to-output and the multiplexer of its blocks are a cycle's
        # worth before the player and the command deframer see the word
        m.submodules.ring_skid = ring_skid = SkidBuffer(shape=ENTRY_LAYOUT)
        wiring.connect(m, ring.o, ring_skid.i)
        wiring.connect(m, ring_skid.o, player.i)
        cmd_skid = self._command_port(m, player, core)
        self._frame_port(m, core, fb, player, cmd_skid)
        self._status(m, receiver, core, lost_to_rom)
        self._video(m, fb)
        return m

    def _input(self, m, rx, receiver, ring):
        """The receiver's bytes: the ROM's until it is played, then the serial
        line's; returns the count of serial bytes dropped meanwhile."""
        lost = Signal(32, name="lost_to_rom")
        # the receiver takes its byte from a register: its CRC check, the
        # ring's write and the status request then start a cycle of their own
        byte = Signal.like(receiver.i.payload, name="rx_byte")
        valid = Signal(name="rx_byte_valid")
        m.d.comb += [receiver.i.valid.eq(valid), receiver.i.payload.eq(byte)]
        if self.rom is None:
            m.d.sync += [valid.eq(rx.o.valid), byte.eq(rx.o.payload)]
            return lost
        m.submodules.rom = rom = RomFeeder(rom=self.rom)
        m.d.sync += rom.room.eq(ring.space >= RomFeeder.ROOM)
        with m.If(rom.active):
            m.d.sync += [valid.eq(rom.o.valid), byte.eq(rom.o.payload)]
            with m.If(rx.o.valid):
                m.d.sync += lost.eq(lost + 1)
        with m.Else():
            m.d.sync += [valid.eq(rx.o.valid), byte.eq(rx.o.payload)]
        return lost

    def _command_port(self, m, player, core):
        # a register slice before the command port: the module's ready runs
        # through the command deframer, and without the slice on through the
        # player and back to the deframer's valid, across a chip whose block
        # RAMs spread the module out (the board's longest path)
        m.submodules.cmd_skid = cmd_skid = SkidBuffer(shape=COMMAND_WORD)
        wiring.connect(m, player.cmd, cmd_skid.i)
        cmd, word = axis_port(core, "s_axis_cmd"), cmd_skid.o
        m.d.comb += [cmd.tdata.eq(word.payload.data), cmd.tlast.eq(word.payload.last),
                     cmd.tvalid.eq(word.valid), word.ready.eq(cmd.tready)]
        # the board has no use for the fragment stream: taken and dropped
        m.d.comb += core.m_axis_frag_tready.eq(1)
        return cmd_skid

    def _frame_port(self, m, core, fb, player, cmd_skid):
        frame = axis_port(core, "m_axis_frame")
        pixel = FRAME_OUT_LAYOUT(frame.tdata)
        m.d.comb += [frame.tready.eq(1),
                     fb.i.valid.eq(frame.tvalid),
                     fb.i.payload.x.eq(pixel.x), fb.i.payload.y.eq(pixel.y),
                     fb.i.payload.rgb.eq(pixel.rgb),
                     player.idle.eq(~core.status.busy & ~fb.busy & ~frame.tvalid
                                    & ~cmd_skid.busy),
                     fb.swap.eq(player.swap),
                     player.swap_pending.eq(fb.swap_pending)]
        with m.If(fb.swapped):
            m.d.sync += self.frames.eq(self.frames + 1)

    def _status(self, m, receiver, core, lost_to_rom):
        m.submodules.sender = sender = PacketSender()
        m.submodules.tx = tx = UartTx(divisor=self.divisor)
        wiring.connect(m, sender.o, tx.i)
        shader = core.status.shader
        status = sender.status
        # (registered: the request is the end of the receiver's CRC check)
        request = Signal(name="status_request")
        m.d.sync += request.eq(receiver.status_request)
        m.d.comb += [
            sender.request.eq(request),
            status.frames.eq(self.frames),
            status.packets.eq(receiver.packets),
            status.bad_packets.eq(receiver.bad_packets),
            status.lost_bytes.eq(receiver.lost_bytes + lost_to_rom),
            status.cmd_errors.eq(core.status.cmd_errors),
            status.polygons.eq(shader.polygons),
            status.phong_polygons.eq(shader.phong_polygons),
            status.fragments.eq(shader.fragments),
            status.cycles.eq(shader.cycles),
            self.uart_tx.eq(tx.tx),
            self.leds.eq(self.frames[:6] | ((receiver.bad_packets != 0) << 6)
                         | ((status.lost_bytes != 0) << 7)),
        ]

    def _video(self, m, fb):
        """The timer, the frame buffer's screen side and the encoders, in the
        pixel domain."""
        m.submodules.timer = timer = DomainRenamer("pixel")(VideoTimer(timing=self.timing))
        for name in ("x", "y", "active", "hsync", "vsync"):
            m.d.comb += getattr(fb, name).eq(getattr(timer, name))
        m.d.comb += fb.vblank.eq(timer.vblank_start)
        # blue carries the syncs in its control periods (C0 HSYNC, C1 VSYNC)
        for i, name in enumerate(("blue", "green", "red")):
            encoder = DomainRenamer("pixel")(TmdsEncoder())
            m.submodules[f"tmds_{name}"] = encoder
            m.d.comb += [encoder.data.eq(fb.rgb[2 - i]), encoder.de.eq(fb.de),
                         self.tmds[i].eq(encoder.symbol)]
            if name == "blue":
                m.d.comb += encoder.c.eq(Cat(fb.hs, fb.vs))
