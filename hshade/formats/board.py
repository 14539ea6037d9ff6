"""The board system's formats: the serial packet, the board's status reply,
the frame buffer's pixel, the video timing and the clocks.

The board top (:mod:`hshade.hdl.board`), the host that talks to it
(``hshade board send``) and the simulated screen (``hshade board sim``)
import these names, so the three agree on every byte and every line.

The serial packet
-----------------

A packet on the serial line (in both directions) is the flag byte
:data:`FLAG` and then, byte-stuffed, its ``type`` (a :class:`PacketType`),
its payload's length in 32-bit words (one byte, at most
:data:`MAX_PACKET_WORDS`), the payload's words (little-endian) and the
16-bit CRC (:data:`PACKET_CRC`, over type, length and payload; low byte
first, so that a good packet leaves the CRC register at its residue).
Stuffing (as HDLC's): a byte equal to :data:`FLAG` or :data:`ESCAPE` is sent
as :data:`ESCAPE` and then the byte XOR :data:`ESCAPE_XOR`, so the flag
appears on the line only where a packet starts. A receiver that sees a flag
starts a new packet whatever the one before it lacked: a dropped or flipped
byte costs its own packet and never the one after it.
"""

import enum
from dataclasses import dataclass

import numpy as np


__all__ = ["FLAG", "ESCAPE", "ESCAPE_XOR", "MAX_PACKET_WORDS", "CrcParameters", "PACKET_CRC", "PacketType",
           "BOARD_STATUS_FIELDS", "packet_bytes", "stuff", "PacketError", "parse_packets",
           "FB_WIDTH", "FB_HEIGHT", "FB_BANKS", "RGB565_BITS", "rgb565", "rgb565_to_888",
           "VideoTiming", "VGA_640X480", "CORE_HZ", "PIXEL_HZ", "TMDS_BIT_HZ", "BAUD",
           "UART_DIVISOR", "TMDS_CONTROL"]

#: The byte that starts every packet, and the stuffing escape (HDLC's).
FLAG = 0x7E
ESCAPE = 0x7D
ESCAPE_XOR = 0x20

#: The longest payload, in 32-bit words (the length is one byte).
MAX_PACKET_WORDS = 255

@dataclass(frozen=True)
class CrcParameters:
    """A CRC in the Rocksoft model's terms (``amaranth.lib.crc.Algorithm``
    takes these keywords; the hardware builds its checker from them)."""
    crc_width: int
    polynomial: int
    initial_crc: int
    reflect_input: bool
    reflect_output: bool
    xor_output: int

    def compute(self, data):
        """The CRC of the bytes ``data`` (reflected CRCs only: the one used)."""
        assert self.reflect_input and self.reflect_output
        poly = int(f"{self.polynomial:0{self.crc_width}b}"[::-1], 2)
        value = self.initial_crc
        for byte in data:
            value ^= byte
            for _ in range(8):
                value = (value >> 1) ^ (poly if value & 1 else 0)
        return value ^ self.xor_output


#: The packet CRC: CRC-16/ISO-HDLC (X.25's: polynomial 0x1021, reflected,
#: initial and final XOR 0xFFFF), over bytes.
PACKET_CRC = CrcParameters(crc_width=16, polynomial=0x1021, initial_crc=0xFFFF,
                           reflect_input=True, reflect_output=True, xor_output=0xFFFF)


class PacketType(enum.IntEnum):
    """What a packet carries."""
    COMMANDS = 1      # host -> board: whole command words of the AXI4-Stream top
    SHOW = 2          # host -> board: the frame drawn so far is complete: show it
    STATUS = 3        # host -> board: send a STATUS_REPLY (no payload)
    STATUS_REPLY = 4  # board -> host: BOARD_STATUS_FIELDS, one word each


#: The words of a STATUS_REPLY, in order (each 32 bits, wrapping).
BOARD_STATUS_FIELDS = (
    "frames",         # frames shown (buffer swaps)
    "packets",        # good packets taken
    "bad_packets",    # packets dropped: CRC, length, stuffing or a flag too early
    "lost_bytes",     # bytes dropped: a serial framing error or the input ring full
    "cmd_errors",     # the AXI4-Stream top's command errors
    "polygons",       # the shading module's counters ...
    "phong_polygons",
    "fragments",
    "cycles",
)


def stuff(raw):
    """``raw`` with every :data:`FLAG` and :data:`ESCAPE` escaped."""
    out = bytearray()
    for byte in raw:
        if byte in (FLAG, ESCAPE):
            out += bytes((ESCAPE, byte ^ ESCAPE_XOR))
        else:
            out.append(byte)
    return bytes(out)


def packet_bytes(kind, words=()):
    """The bytes on the line of one packet of ``kind`` carrying ``words``."""
    words = [int(w) for w in words]
    if len(words) > MAX_PACKET_WORDS:
        raise ValueError(f"a packet carries at most {MAX_PACKET_WORDS} words, not {len(words)}")
    if any(not 0 <= w < 1 << 32 for w in words):
        raise ValueError("packet words must be 32-bit unsigned integers")
    body = bytes((PacketType(kind), len(words))) + b"".join(w.to_bytes(4, "little")
                                                            for w in words)
    check = PACKET_CRC.compute(body)
    return bytes((FLAG,)) + stuff(body + check.to_bytes(2, "little"))


class PacketError(ValueError):
    """A packet that :func:`parse_packets` could not take."""


def _unstuff(chunk):
    out, escaped = bytearray(), False
    for byte in chunk:
        if escaped:
            out.append(byte ^ ESCAPE_XOR)
            escaped = False
        elif byte == ESCAPE:
            escaped = True
        else:
            out.append(byte)
    # (an escape at the very end leaves the body a byte short, which the
    # length check catches if the packet needed that byte; stray bytes after
    # a whole packet are ignored, as the receiver ignores them)
    return bytes(out)


def _parse_one(chunk):
    body = _unstuff(chunk)
    if len(body) < 4:
        raise PacketError(f"a packet of {len(body)} bytes is shorter than its header and CRC")
    kind, length = body[0], body[1]
    if len(body) < 2 + 4 * length + 2:
        raise PacketError(f"a packet of {length} words ends after {len(body)} bytes")
    body = body[:2 + 4 * length + 2]
    if PACKET_CRC.compute(body[:-2]) != int.from_bytes(body[-2:], "little"):
        raise PacketError("the packet's CRC is wrong")
    try:
        kind = PacketType(kind)
    except ValueError:
        raise PacketError(f"unknown packet type {kind}") from None
    words = [int.from_bytes(body[2 + 4 * i:6 + 4 * i], "little") for i in range(length)]
    return kind, words


def parse_packets(line):
    """The packets in the bytes ``line``: a list of ``(PacketType, words)``
    or :class:`PacketError` (one per bad packet, in place); bytes before the
    first flag are skipped, as a receiver skips them."""
    chunks = bytes(line).split(bytes((FLAG,)))[1:]
    out = []
    for chunk in chunks:
        try:
            out.append(_parse_one(chunk))
        except PacketError as error:
            out.append(error)
    return out


# -- the frame buffer --------------------------------------------------------

#: The frame the board draws and shows (doubled, on a 640 x 480 screen).
FB_WIDTH, FB_HEIGHT = 320, 240

#: Frame buffers: one shown, one drawn, swapped in vertical blanking.
FB_BANKS = 2

#: A frame buffer pixel: RGB565, red in the high bits.
RGB565_BITS = (5, 6, 5)


def rgb565(rgb):
    """The frame buffer words of 8-bit ``rgb`` (..., 3): each channel's top
    bits, red at bit 11, green at bit 5, blue at bit 0."""
    rgb = np.asarray(rgb, dtype=np.uint32)
    r, g, b = (rgb[..., i] >> (8 - bits) for i, bits in enumerate(RGB565_BITS))
    return ((r << 11) | (g << 5) | b).astype(np.uint16)


def rgb565_to_888(word):
    """The 8-bit channels the screen shows for frame buffer words: each
    channel's bits, then its top bits again below them (so 0 is 0 and all
    ones is 255)."""
    word = np.asarray(word, dtype=np.uint32)
    channels = ((word >> 11) & 0x1F, (word >> 5) & 0x3F, word & 0x1F)
    out = []
    for value, bits in zip(channels, RGB565_BITS):
        out.append((value << (8 - bits)) | (value >> (2 * bits - 8)))
    return np.stack(out, axis=-1).astype(np.uint8)


# -- video and clocks --------------------------------------------------------

@dataclass(frozen=True)
class VideoTiming:
    """One video mode: each axis's active, front porch, sync and back
    porch, in pixels and lines; the syncs' active level."""
    h_active: int
    h_front: int
    h_sync: int
    h_back: int
    v_active: int
    v_front: int
    v_sync: int
    v_back: int
    sync_active: int = 0        # both syncs are active low

    @property
    def h_total(self):
        return self.h_active + self.h_front + self.h_sync + self.h_back

    @property
    def v_total(self):
        return self.v_active + self.v_front + self.v_sync + self.v_back

    @property
    def h_sync_start(self):
        return self.h_active + self.h_front

    @property
    def v_sync_start(self):
        return self.v_active + self.v_front


#: 640 x 480 at 60 Hz (the VESA / industry-standard mode): 800 x 525 in all.
VGA_640X480 = VideoTiming(h_active=640, h_front=16, h_sync=96, h_back=48,
                          v_active=480, v_front=10, v_sync=2, v_back=33)

#: The board's clocks: the module's, the pixels', the TMDS bits' (sent on
#: both edges of a 125 MHz clock). One PLL makes all three from the board's
#: 25 MHz oscillator (VCO 750 MHz: divided by 15, 30 and 6). The core runs
#: at 50 MHz, not 75: at 75 the command path of the module, spread among
#: the frame buffer's 150 block RAMs, missed on one placer seed of two
#: (72.6 and 76.9 MHz; docs/board.md).
CORE_HZ = 50_000_000
PIXEL_HZ = 25_000_000
TMDS_BIT_HZ = 10 * PIXEL_HZ

#: The serial line: 8N1 at 2 Mbaud, exactly 25 core clocks a bit (the
#: FT231X's 3 Mbaud would be 16.7; 2 Mbaud is one of its exact rates).
BAUD = 2_000_000
UART_DIVISOR = CORE_HZ // BAUD
assert UART_DIVISOR * BAUD == CORE_HZ

#: DVI's control period symbols, by (C1, C0) = (bit 1, bit 0) of the index
#: (on the blue channel C0 is HSYNC and C1 VSYNC), LSB sent first.
TMDS_CONTROL = (0b1101010100, 0b0010101011, 0b0101010100, 0b1010101011)
