"""The serial link's packets: the receiver that checks them, the ring that
holds their command words until they are whole and good, and the sender of
the status reply.

::

    bytes ─► PacketReceiver ─ w, commit, rollback ─► PacketRing ─► o (entries)
                   └─ status_request ─► PacketSender ─► bytes

The packet (:mod:`hshade.formats.board`) is the flag byte, then, stuffed,
its type, its length in words, the payload's words little-endian and the
CRC. The receiver cannot wait (a serial line has no flow control), so it
writes every payload word into the ring as it arrives, speculatively, and
at the packet's end either commits the words (the CRC is good) or rolls
them back; the ring shows only committed entries. Whatever goes wrong
inside a packet, the receiver drops it and looks for the next flag, so a
bad packet never costs the one after it.
"""

import dataclasses

from amaranth.hdl import Cat, Const, Module, Mux, Signal
from amaranth.lib import crc, data, enum, stream, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out
from amaranth.utils import exact_log2

from ...formats.board import (BOARD_STATUS_FIELDS, ESCAPE, ESCAPE_XOR, FLAG, MAX_PACKET_WORDS,
                              PACKET_CRC, PacketType)
from ..pipeline import can_take, payload_register
from .uart import RX_BYTE


__all__ = ["ENTRY_LAYOUT", "BOARD_STATUS", "RING_MIN_DEPTH", "packet_crc", "check_ring_depth",
           "PacketReceiver", "PacketRing", "PacketSender"]

#: An entry of the input ring: a command word (``last`` on the last word of
#: a COMMANDS packet), or a SHOW marker (``show`` high, ``word`` zero).
ENTRY_LAYOUT = data.StructLayout({"word": 32, "last": 1, "show": 1})

#: The status reply's words (:data:`BOARD_STATUS_FIELDS`), word 0 at bit 0.
BOARD_STATUS = data.StructLayout({name: 32 for name in BOARD_STATUS_FIELDS})

#: The shallowest ring.
RING_MIN_DEPTH = 16


def packet_crc():
    """A byte-wide :class:`amaranth.lib.crc.Processor` of :data:`PACKET_CRC`."""
    return crc.Algorithm(**dataclasses.asdict(PACKET_CRC))(data_width=8).create()


class _RxState(enum.Enum, shape=3):
    IDLE = 0      # outside a packet: bytes are ignored until a flag
    TYPE = 1      # the next byte is the type
    LENGTH = 2    # ... the length
    PAYLOAD = 3   # ... byte ``lane`` of payload word ``index``
    CRC_LO = 4    # ... the CRC's low byte
    CRC_HI = 5    # ... the CRC's high byte: the packet ends with it


class PacketReceiver(wiring.Component):
    """Packets from bytes: payload words into the ring, committed when the
    packet is good.

    A flag (not escaped) always starts a packet; one unfinished is then
    rolled back and counted bad. Bytes outside a packet (before the first
    flag, or after a packet's CRC and before the next flag) are ignored.
    Each payload word is written to ``w`` on the cycle its fourth byte
    arrives; if ``w.ready`` is low then (the ring is full) the packet is
    bad. The header is checked when the length arrives, the CRC with its
    high byte: at each packet's end exactly one of ``commit`` and
    ``rollback`` pulses. A good COMMANDS packet is committed (its last word
    written with ``last``; one of length 0 writes nothing), a good SHOW
    writes one SHOW entry in the cycle it commits, a good STATUS pulses
    ``status_request``. Bad: a wrong CRC, a type the host does not send
    (STATUS_REPLY, or unknown), a COMMANDS length over ``max_words``, a
    SHOW or STATUS with a payload, a flag before the packet's end (an
    escape before a flag among them), the ring full, or a byte with
    ``error`` inside the packet. One byte a cycle at most; the receiver
    never waits.

    Parameters
    ----------
    max_words : the longest COMMANDS payload taken, 1 .. MAX_PACKET_WORDS
        (keyword-only; a ring shallower than it drops the longer packets)

    Members
    -------
    i : In(stream.Signature(RX_BYTE, always_ready=True))
        The line's bytes; ``error`` a framing error.
    w : Out(stream.Signature(ENTRY_LAYOUT))
        Speculative writes into the ring, each ``valid`` one cycle; the
        ring's ``ready`` low means full (the write is lost, and its packet).
    commit : Out(1)
        Pulse: keep the entries written since the last commit or rollback,
        with the one written in the same cycle.
    rollback : Out(1)
        Pulse: throw them away.
    status_request : Out(1)
        Pulse: a good STATUS packet.
    packets : Out(32)
        Good packets (wraps).
    bad_packets : Out(32)
        Bad packets (wraps).
    lost_bytes : Out(32)
        Bytes with ``error``, inside a packet or not (wraps).
    """
    def __init__(self, *, max_words=MAX_PACKET_WORDS):
        if isinstance(max_words, bool) or not isinstance(max_words, int) \
                or not 1 <= max_words <= MAX_PACKET_WORDS:
            raise ValueError(f"max_words must be an integer in 1..{MAX_PACKET_WORDS}, "
                             f"not {max_words!r}")
        self.max_words = max_words
        super().__init__({
            "i": In(stream.Signature(RX_BYTE, always_ready=True)),
            "w": Out(stream.Signature(ENTRY_LAYOUT)),
            "commit": Out(1),
            "rollback": Out(1),
            "status_request": Out(1),
            "packets": Out(32),
            "bad_packets": Out(32),
            "lost_bytes": Out(32),
        })

    def elaborate(self, platform):
        m = Module()
        m.submodules.crc = checker = packet_crc()
        state = Signal(_RxState, name="rx_state")
        escaped = Signal(name="rx_escaped")
        raw, error = self.i.payload.data, self.i.payload.error
        in_packet = state != _RxState.IDLE
        clean = self.i.valid & ~error
        flag = clean & (raw == FLAG)
        escape = clean & in_packet & ~escaped & (raw == ESCAPE)
        # a byte of the packet, unstuffed
        byte = Signal(8, name="rx_byte")
        taken = Signal(name="rx_taken")
        m.d.comb += [byte.eq(raw ^ Mux(escaped, ESCAPE_XOR, 0)),
                     taken.eq(clean & in_packet & (raw != FLAG) & ~escape)]
        # the packet's end, this cycle: good or bad (never both)
        good, bad = Signal(name="rx_good"), Signal(name="rx_bad")
        m.d.comb += [self.commit.eq(good), self.rollback.eq(bad),
                     checker.start.eq(flag), checker.data.eq(byte),
                     checker.valid.eq(taken & ((state == _RxState.TYPE) | (state == _RxState.LENGTH)
                                               | (state == _RxState.PAYLOAD)))]
        with m.If(good):
            m.d.sync += self.packets.eq(self.packets + 1)
        with m.If(bad):
            m.d.sync += self.bad_packets.eq(self.bad_packets + 1)

        with m.If(self.i.valid & error):
            m.d.sync += self.lost_bytes.eq(self.lost_bytes + 1)
            with m.If(in_packet):
                m.d.comb += bad.eq(1)
                m.d.sync += state.eq(_RxState.IDLE)
        with m.Elif(flag):
            m.d.comb += bad.eq(in_packet)
            m.d.sync += [state.eq(_RxState.TYPE), escaped.eq(0)]
        with m.Elif(escape):
            m.d.sync += escaped.eq(1)
        with m.Elif(taken):
            m.d.sync += escaped.eq(0)
            self._packet_byte(m, state, byte, checker, good, bad)
        return m

    def _packet_byte(self, m, state, byte, checker, good, bad):
        """The packet's next byte, ``byte``, taken in ``state``."""
        kind = Signal(8, name="rx_type")
        length = Signal(8, name="rx_length")
        index = Signal(8, name="rx_word_index")    # words written
        lane = Signal(2, name="rx_lane")           # bytes of the word so far
        partial = Signal(24, name="rx_partial", reset_less=True)
        crc_lo = Signal(8, name="rx_crc_lo", reset_less=True)
        entry = self.w.payload
        # (if/elif rather than a switch, whose Verilog is a case statement
        # without a default that Verilator's CASEINCOMPLETE flags)
        with m.If(state == _RxState.TYPE):
            m.d.sync += [kind.eq(byte), state.eq(_RxState.LENGTH)]
        with m.Elif(state == _RxState.LENGTH):
            m.d.sync += [length.eq(byte), index.eq(0), lane.eq(0)]
            with m.If(~self._header_ok(kind, byte)):
                m.d.comb += bad.eq(1)
                m.d.sync += state.eq(_RxState.IDLE)
            with m.Else():
                m.d.sync += state.eq(Mux(byte == 0, _RxState.CRC_LO, _RxState.PAYLOAD))
        with m.Elif(state == _RxState.PAYLOAD):
            # the bytes so far shift down, so the first is at bit 0
            m.d.sync += [lane.eq(lane + 1), partial.eq(Cat(partial[8:], byte))]
            with m.If(lane == 3):
                final = index + 1 == length
                m.d.comb += [self.w.valid.eq(1), entry.word.eq(Cat(partial, byte)),
                             entry.last.eq(final)]
                m.d.sync += index.eq(index + 1)
                with m.If(~self.w.ready):
                    m.d.comb += bad.eq(1)
                    m.d.sync += state.eq(_RxState.IDLE)
                with m.Elif(final):
                    m.d.sync += state.eq(_RxState.CRC_LO)
        with m.Elif(state == _RxState.CRC_LO):
            m.d.sync += [crc_lo.eq(byte), state.eq(_RxState.CRC_HI)]
        with m.Else():
            m.d.sync += state.eq(_RxState.IDLE)
            # the CRC bytes are not fed to the checker, so it holds the
            # body's CRC (its last byte went in two cycles ago or more)
            crc_ok = checker.crc == Cat(crc_lo, byte)
            show = kind == PacketType.SHOW
            m.d.comb += [self.w.valid.eq(crc_ok & show), entry.show.eq(1)]
            ok = crc_ok & (~show | self.w.ready)
            m.d.comb += [good.eq(ok), bad.eq(~ok),
                         self.status_request.eq(ok & (kind == PacketType.STATUS))]

    def _header_ok(self, kind, length):
        """Whether a packet of type ``kind`` and ``length`` words is one the
        board takes."""
        # (a length byte is never over 255: no comparator then)
        fits = Const(1) if self.max_words >= 255 else length <= self.max_words
        return (((kind == PacketType.COMMANDS) & fits)
                | (((kind == PacketType.SHOW) | (kind == PacketType.STATUS)) & (length == 0)))


def check_ring_depth(depth):
    """Raise unless ``depth`` is a power of two of at least :data:`RING_MIN_DEPTH`."""
    if isinstance(depth, bool) or not isinstance(depth, int) or depth < RING_MIN_DEPTH \
            or depth & (depth - 1):
        raise ValueError(f"depth must be a power of two of at least {RING_MIN_DEPTH}, "
                         f"not {depth!r}")


class PacketRing(wiring.Component):
    """A ring of entries written speculatively: only committed entries can be
    read, in the order written.

    A write goes in while ``w.ready`` (not full); ``commit`` keeps every
    entry written since the last commit or rollback, the one written in
    the same cycle included, and ``rollback`` throws them away (it wins
    over a commit in the same cycle). The read port's output register is
    the output stage: an entry is read from memory when ``o`` can take one,
    and the port holds it while ``o`` stalls, so entries leave one a cycle
    while both sides flow. A committed entry is on ``o`` two cycles after
    the commit. A slot is free again once its entry has left ``o``.

    Parameters
    ----------
    depth : entries, a power of two of at least 16 (keyword-only; 2048 by
        default)

    Members
    -------
    w : In(stream.Signature(ENTRY_LAYOUT))
        The writes; ``ready`` is not full.
    commit : In(1)
    rollback : In(1)
    o : Out(stream.Signature(ENTRY_LAYOUT))
        The committed entries, in order.
    space : Out(range(depth + 1))
        Free entries: ``depth`` less every entry held, uncommitted ones and
        the one on ``o`` included (a feeder that can wait waits for room for
        a whole packet).
    """
    def __init__(self, *, depth=2048):
        check_ring_depth(depth)
        self.depth = depth
        super().__init__({
            "w": In(stream.Signature(ENTRY_LAYOUT)),
            "commit": In(1),
            "rollback": In(1),
            "o": Out(stream.Signature(ENTRY_LAYOUT)),
            "space": Out(range(depth + 1)),
        })

    def elaborate(self, platform):
        m = Module()
        bits = exact_log2(self.depth)
        m.submodules.memory = memory = Memory(shape=ENTRY_LAYOUT, depth=self.depth, init=[])
        write, read = memory.write_port(), memory.read_port()
        # pointers of one bit more than an address, so full and empty differ
        written = Signal(bits + 1, name="write_ptr")     # the next slot written
        committed = Signal(bits + 1, name="commit_ptr")  # the end of the committed entries
        oldest = Signal(bits + 1, name="oldest_ptr")     # the oldest entry held
        head = Signal(bits + 1, name="read_ptr")         # the next entry read from memory
        used = Signal(bits + 1, name="used")
        m.d.comb += [head.eq(oldest + self.o.valid), used.eq(written - oldest),
                     self.w.ready.eq(used != self.depth),
                     self.space.eq(self.depth - used)]

        put = self.w.valid & self.w.ready
        after = Signal(bits + 1, name="write_next")
        m.d.comb += [write.addr.eq(written[:bits]), write.data.eq(self.w.payload),
                     write.en.eq(put), after.eq(written + put)]
        with m.If(self.rollback):
            m.d.sync += written.eq(committed)
        with m.Elif(self.commit):
            m.d.sync += [written.eq(after), committed.eq(after)]
        with m.Else():
            m.d.sync += written.eq(after)

        # the slot read is committed, so never the one written this cycle
        load = can_take(self.o) & (head != committed)
        m.d.comb += [read.addr.eq(head[:bits]), read.en.eq(load),
                     self.o.payload.eq(read.data)]
        with m.If(self.o.valid & self.o.ready):
            m.d.sync += oldest.eq(oldest + 1)
        with m.If(load):
            m.d.sync += self.o.valid.eq(1)
        with m.Elif(self.o.ready):
            m.d.sync += self.o.valid.eq(0)
        return m


class PacketSender(wiring.Component):
    """The status reply: a STATUS_REPLY packet of ``status``'s words.

    A reply starts (its flag loaded on ``o``) when ``o`` can take a byte and
    a request is waiting, ``status`` snapshotted in that cycle, so a reply
    is one instant's counters. A request while a reply goes out is kept
    and served right after it (requests meanwhile are one). The bytes are
    the flag, then stuffed the type, the length, the words little-endian
    and the CRC low byte first: ``packet_bytes(PacketType.STATUS_REPLY,
    words)`` exactly, one byte a cycle while ``o`` takes them.

    Members
    -------
    request : In(1)
        Pulse: send a reply.
    status : In(BOARD_STATUS)
    o : Out(stream.Signature(8))
        The bytes on the line (to a UartTx).
    """
    request: In(1)
    status: In(BOARD_STATUS)
    o: Out(stream.Signature(8))

    #: The body's bytes: type, length and the words (the CRC follows).
    BODY_BYTES = 2 + 4 * len(BOARD_STATUS_FIELDS)

    def elaborate(self, platform):
        m = Module()
        m.submodules.crc = crc_unit = packet_crc()
        n = self.BODY_BYTES
        sending = Signal(name="tx_sending")
        waiting = Signal(name="tx_request")     # a request not yet served
        escaping = Signal(name="tx_escaping")   # the escape went out; its byte is next
        index = Signal(range(n + 2), name="tx_index")   # the body or CRC byte going out
        # the body's bytes still to go, the next in the low byte (data: no reset)
        body = Signal(8 * n, name="tx_body", reset_less=True)
        out = payload_register(m, self.o.payload, name="tx_out")
        raw = Signal(8, name="tx_raw")
        m.d.comb += raw.eq(Mux(index == n, crc_unit.crc[:8],
                               Mux(index == n + 1, crc_unit.crc[8:], body[:8])))
        # the raw byte at ``index`` leaves, escaped or not
        advance = Signal(name="tx_advance")
        start = Signal(name="tx_start")
        m.d.comb += [crc_unit.start.eq(start), crc_unit.data.eq(raw),
                     crc_unit.valid.eq(advance & (index < n))]

        with m.If(self.request):
            m.d.sync += waiting.eq(1)
        with m.If(self.o.ready):
            m.d.sync += self.o.valid.eq(0)
        with m.If(can_take(self.o)):
            with m.If(~sending):
                m.d.comb += start.eq(waiting | self.request)
            with m.Elif(escaping):
                m.d.comb += advance.eq(1)
                m.d.sync += [self.o.valid.eq(1), out.eq(raw ^ ESCAPE_XOR), escaping.eq(0)]
            with m.Elif((raw == FLAG) | (raw == ESCAPE)):
                m.d.sync += [self.o.valid.eq(1), out.eq(ESCAPE), escaping.eq(1)]
            with m.Else():
                m.d.comb += advance.eq(1)
                m.d.sync += [self.o.valid.eq(1), out.eq(raw)]
        with m.If(start):
            header = Cat(Const(PacketType.STATUS_REPLY, 8), Const(len(BOARD_STATUS_FIELDS), 8))
            m.d.sync += [self.o.valid.eq(1), out.eq(FLAG), sending.eq(1), waiting.eq(0),
                         index.eq(0), body.eq(Cat(header, self.status.as_value()))]
        with m.If(advance):
            m.d.sync += [index.eq(index + 1), body.eq(body >> 8)]
            with m.If(index == n + 1):
                m.d.sync += sending.eq(0)
        return m
