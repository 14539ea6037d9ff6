"""What the input ring feeds: command words to the AXI4-Stream top, and at
each SHOW entry the frame buffer swap, once the frame is drawn.

And the built-in picture's feeder: a frame's packets in a ROM, played into
the packet receiver at power-up as if they came over the serial line.
"""

from amaranth.hdl import Module, Signal
from amaranth.lib import data, enum, stream, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from ...formats.board import MAX_PACKET_WORDS
from .link import ENTRY_LAYOUT
from .uart import RX_BYTE


__all__ = ["COMMAND_WORD", "SETTLE_CYCLES", "CommandPlayer", "RomFeeder"]

#: A command word and its ``tlast`` (the AXI4-Stream top's command port).
COMMAND_WORD = data.StructLayout({"data": 32, "last": 1})

#: Cycles the drawing must be idle before a swap: the AXI4-Stream top's
#: ``busy`` is a register that rises a cycle after a command is taken (the
#: words on their way to it and the frame writer's pixel are in ``idle``
#: themselves); four quiet cycles in a row cover that with room to spare.
SETTLE_CYCLES = 4


class _State(enum.Enum, shape=2):
    PASS = 0     # command words go through
    SETTLE = 1   # a SHOW is at the head: wait for the drawing to finish
    SWAP = 2     # the swap is asked for: wait for the vertical blank


class CommandPlayer(wiring.Component):
    """The ring's entries in order: a command word goes to ``cmd`` (its
    ``last`` as ``tlast``); a SHOW entry waits until the drawing has been
    idle :data:`SETTLE_CYCLES` cycles, asks for the swap and is taken when
    the swap is done, so the words behind it wait in the ring.

    Members
    -------
    i : In(stream.Signature(ENTRY_LAYOUT))      the ring's output
    cmd : Out(stream.Signature(COMMAND_WORD))   to the command port
    idle : In(1)          nothing is being drawn or written
    swap : Out(1)         pulse: show the frame drawn
    swap_pending : In(1)  the swap has not happened yet
    """
    i: In(stream.Signature(ENTRY_LAYOUT))
    cmd: Out(stream.Signature(COMMAND_WORD))
    idle: In(1)
    swap: Out(1)
    swap_pending: In(1)

    def elaborate(self, platform):
        m = Module()
        entry = self.i.payload
        state = Signal(_State, name="player_state")
        quiet = Signal(range(SETTLE_CYCLES + 1), name="quiet_cycles")
        m.d.comb += [self.cmd.payload.data.eq(entry.word),
                     self.cmd.payload.last.eq(entry.last)]
        with m.Switch(state):
            with m.Case(_State.PASS):
                m.d.comb += [self.cmd.valid.eq(self.i.valid & ~entry.show),
                             self.i.ready.eq(self.cmd.ready & ~entry.show)]
                with m.If(self.i.valid & entry.show):
                    m.d.sync += [state.eq(_State.SETTLE), quiet.eq(0)]
            with m.Case(_State.SETTLE):
                m.d.sync += quiet.eq(quiet + 1)
                with m.If(~self.idle):
                    m.d.sync += quiet.eq(0)
                with m.Elif(quiet == SETTLE_CYCLES - 1):
                    m.d.comb += self.swap.eq(1)
                    m.d.sync += state.eq(_State.SWAP)
            with m.Case(_State.SWAP):
                # (the request is seen as pending from the cycle after it)
                with m.If(~self.swap_pending):
                    m.d.comb += self.i.ready.eq(1)
                    m.d.sync += state.eq(_State.PASS)
        return m


class RomFeeder(wiring.Component):
    """A frame's packet bytes from a ROM into the packet receiver, once,
    from reset; a byte goes only while the ring has room for a whole
    packet (``room``), so the ROM never overflows it.

    Parameters
    ----------
    rom : bytes
        The bytes, as on the serial line (``hshade.formats.board.packet_bytes``).

    Members
    -------
    o : Out(stream.Signature(RX_BYTE, always_ready=True))
    room : In(1)    the ring has space for a whole packet
    active : Out(1) bytes are still to go, or on their way to ``o``
    """
    #: the ring space that ``room`` should stand for: a whole packet, the
    #: SHOW entry, and the word of the bytes still in the feeder's and the
    #: receiver's registers when ``room`` (a registered comparison) is seen
    ROOM = MAX_PACKET_WORDS + 2

    #: cycles from a byte's take to its beat on ``o``: the block RAM's read,
    #: then an output register (the RAM's clock-to-output is most of a
    #: core clock cycle on its own)
    latency = 2

    o: Out(stream.Signature(RX_BYTE, always_ready=True))
    room: In(1)
    active: Out(1)

    def __init__(self, *, rom):
        if not isinstance(rom, (bytes, bytearray)) or not rom:
            raise TypeError(f"rom must be non-empty bytes, not {type(rom).__name__}")
        self.rom = bytes(rom)
        super().__init__()

    def elaborate(self, platform):
        m = Module()
        m.submodules.rom = rom = Memory(shape=8, depth=len(self.rom), init=self.rom)
        read = rom.read_port(domain="sync")
        ptr = Signal(range(len(self.rom) + 1), name="rom_ptr")
        more = ptr != len(self.rom)
        take = more & self.room
        m.d.comb += [read.addr.eq(ptr), read.en.eq(take)]
        with m.If(take):
            m.d.sync += ptr.eq(ptr + 1)
        read_valid = Signal(name="rom_read_valid")
        m.d.comb += self.active.eq(more | read_valid | self.o.valid)
        m.d.sync += [read_valid.eq(take), self.o.valid.eq(read_valid),
                     self.o.payload.data.eq(read.data)]
        m.d.comb += self.o.payload.error.eq(0)
        return m
