"""The serial line's bytes for the link's tests (test_board_link.py): random
packets, the faults done to them, and what the receiver and its ring must
give for a line, from the Python reference (``parse_packets``).

A line is a list of items ``(byte, error)``: ``error`` is the UART's
framing error, which the reference's bytes cannot carry. An error byte
costs the packet of its chunk (the stretch from a flag to the next; the
tests put them inside packets, or before the first flag)."""

import random
from dataclasses import dataclass, field

from hshade.formats.board import (ESCAPE, FLAG, MAX_PACKET_WORDS, PACKET_CRC, PacketError,
                                  PacketType, parse_packets, stuff)


__all__ = ["special_words", "random_packets", "items", "entries_of", "Expected", "expect", "garbage",
           "raw_packet", "flip", "drop", "insert", "mark_error"]


def special_words(rng, count):
    """``count`` random words, a quarter of their bytes FLAG or ESCAPE (the
    bytes the stuffing escapes)."""
    words = []
    for _ in range(count):
        raw = [rng.choice((FLAG, ESCAPE)) if rng.random() < 0.25 else rng.randrange(256)
               for _ in range(4)]
        words.append(int.from_bytes(bytes(raw), "little"))
    return words


def random_packets(rng, count, *, max_total=1500):
    """``count`` random ``(kind, words)`` the board takes: COMMANDS of 0, 1,
    the most or any number of words, SHOW and STATUS; at most
    ``max_total`` words in all (a ring of 2048 never fills)."""
    out, total = [], 0
    for _ in range(count):
        pick = rng.random()
        if pick < 0.15:
            out.append((PacketType.SHOW, []))
        elif pick < 0.3:
            out.append((PacketType.STATUS, []))
        else:
            length = rng.choice((0, 1, MAX_PACKET_WORDS, rng.randrange(MAX_PACKET_WORDS + 1)))
            length = min(length, max_total - total)
            total += length
            out.append((PacketType.COMMANDS, special_words(rng, length)))
    return out


def items(line, error=0):
    """The bytes ``line`` as a line's items."""
    return [(byte, error) for byte in line]


def entries_of(kind, words):
    """The ring entries of a good packet: a COMMANDS packet's words (``last``
    on the last), or a SHOW marker."""
    if kind == PacketType.SHOW:
        return [{"word": 0, "last": 0, "show": 1}]
    return [{"word": w, "last": int(k == len(words) - 1), "show": 0} for k, w in enumerate(words)]


@dataclass
class Expected:
    """What the receiver and ring give for a line."""
    entries: list = field(default_factory=list)
    packets: int = 0
    bad_packets: int = 0
    lost_bytes: int = 0
    status_requests: int = 0


def _chunks(line):
    """The line's items split at its flags (the first, before any flag)."""
    chunks = [[]]
    for byte, error in line:
        if byte == FLAG and not error:
            chunks.append([])
        else:
            chunks[-1].append((byte, error))
    return chunks


def _taken(result, max_words):
    """Whether the board takes the reference's parse ``result``: a good
    packet of a type the host sends, its length allowed."""
    if isinstance(result, PacketError):
        return False
    kind, words = result
    if kind == PacketType.COMMANDS:
        return len(words) <= max_words
    return kind in (PacketType.SHOW, PacketType.STATUS) and not words


def expect(line, *, max_words=MAX_PACKET_WORDS, ring_depth=None):
    """What the link gives for ``line``. ``ring_depth``: the ring's output
    is held until the line has gone in, so a good packet whose entries do
    not fit in what is left of a ring that deep is dropped (bad)."""
    out = Expected(lost_bytes=sum(error for _, error in line))
    for chunk in _chunks(line)[1:]:
        if any(error for _, error in chunk):
            out.bad_packets += 1
            continue
        result = parse_packets(bytes((FLAG,)) + bytes(b for b, _ in chunk))[0]
        entries = entries_of(*result) if _taken(result, max_words) else None
        if entries is not None and ring_depth is not None \
                and len(out.entries) + len(entries) > ring_depth:
            entries = None
        if entries is None:
            out.bad_packets += 1
            continue
        out.packets += 1
        out.entries += entries
        out.status_requests += result[0] == PacketType.STATUS
    return out


def raw_packet(kind, words=()):
    """A packet's line with any ``kind`` byte (one the reference's
    ``packet_bytes`` would refuse), its CRC right."""
    body = bytes((kind, len(words))) + b"".join(w.to_bytes(4, "little") for w in words)
    return bytes((FLAG,)) + stuff(body + PACKET_CRC.compute(body).to_bytes(2, "little"))


def flip(line, position, bit):
    """``line`` with bit ``bit`` of its byte at ``position`` flipped."""
    out = list(line)
    byte, error = out[position]
    out[position] = (byte ^ (1 << bit), error)
    return out


def drop(line, position):
    """``line`` without its item at ``position``."""
    return list(line[:position]) + list(line[position + 1:])


def insert(line, position, new):
    """``line`` with the items ``new`` before ``position``."""
    return list(line[:position]) + list(new) + list(line[position:])


def mark_error(line, position):
    """``line`` with a framing error on its byte at ``position``."""
    out = list(line)
    out[position] = (out[position][0], 1)
    return out


def garbage(seed, count):
    """``count`` random bytes that hold no flag, the last an escape (which,
    outside a packet, escapes nothing)."""
    rng = random.Random(seed)
    return bytes(rng.choice([b for b in range(256) if b != FLAG]) for _ in range(count - 1)) \
        + bytes((ESCAPE,))
