"""The host's side of the board's serial link: a frame's commands as the
packets of :mod:`hshade.formats.board`, sent to the board, and its status
asked for and read back.

A frame goes as COMMANDS packets of whole commands (the board gives each
packet to the AXI4-Stream top with ``tlast`` on its last word, and the top
drops a command cut by ``tlast``), then a SHOW packet (the board swaps its
frame buffers at the next vertical blanking). A STATUS packet asks for a
STATUS_REPLY: the :data:`~hshade.formats.board.BOARD_STATUS_FIELDS`.

:func:`open_port` takes a device (``/dev/ttyUSB0``, ``COM3``) or any URL
``serial.serial_for_url`` takes (``loop://``, ``socket://host:port``); a
port that cannot be opened, a board that does not answer and a line that
fails are :class:`BoardError`, one line naming the port.
"""

import errno
import os
import re
import time
from dataclasses import dataclass

import serial

from ...formats import ShaderConfig
from ...formats.board import (BAUD, BOARD_STATUS_FIELDS, FB_HEIGHT, FB_WIDTH, FLAG,
                              MAX_PACKET_WORDS, PacketError, PacketType, packet_bytes,
                              parse_packets)
from ...model.scene import get_scene
from ..host.commands import DEFAULT_TILE, prepare_tiles
from ..host.words import command_words, commands_of


__all__ = ["BoardError", "BoardTimeout", "READ_TIMEOUT", "STATUS_TIMEOUT", "BOARD_FRAME",
           "frame_packets", "frame_stream", "board_frame_commands", "BoardFrame", "board_frames",
           "status_request", "reply_status", "read_status", "send_frame", "send_frames",
           "open_port"]

#: How long one read of the port waits for a byte, in seconds: how often
#: :func:`read_status` looks at its deadline.
READ_TIMEOUT = 0.05

#: How long the board has to answer a STATUS packet, in seconds, once the
#: bytes before it are on the line: it answers as soon as it has parsed
#: the packet, so a second is ample and a silent board is found quickly.
STATUS_TIMEOUT = 1.0

#: The board's frame, (width, height).
BOARD_FRAME = (FB_WIDTH, FB_HEIGHT)

#: The fractional bits of the positions sent: the module's default build,
#: which the board's top instantiates.
_SUBPIXEL_BITS = ShaderConfig().subpixel_bits


class BoardError(OSError):
    """The board's port cannot be opened or used, or the board does not
    answer: one line, naming the port."""


class BoardTimeout(BoardError, TimeoutError):
    """The board did not send its status reply in time."""


# -- frames as packets -------------------------------------------------------

def frame_packets(commands, *, subpixel_bits=_SUBPIXEL_BITS):
    """The packets (``bytes`` each) of one frame: ``commands`` (command
    dicts, or their word stream) in COMMANDS packets of whole commands, each
    filled with as many as fit in :data:`MAX_PACKET_WORDS` words, then a SHOW
    packet."""
    packets, words = [], []
    for command in commands_of(commands, subpixel_bits=subpixel_bits):
        more = command_words(command, subpixel_bits=subpixel_bits)
        if len(more) > MAX_PACKET_WORDS:
            raise ValueError(f"a command of {len(more)} words does not fit in a packet of "
                             f"{MAX_PACKET_WORDS}")
        if len(words) + len(more) > MAX_PACKET_WORDS:
            packets.append(packet_bytes(PacketType.COMMANDS, words))
            words = []
        words += more
    if words:
        packets.append(packet_bytes(PacketType.COMMANDS, words))
    packets.append(packet_bytes(PacketType.SHOW))
    return packets


def frame_stream(commands, *, subpixel_bits=_SUBPIXEL_BITS):
    """The bytes of :func:`frame_packets`, one packet after the other."""
    return b"".join(frame_packets(commands, subpixel_bits=subpixel_bits))


def board_frame_commands(scene, mode, *, spin=0.0, subpixel_bits=_SUBPIXEL_BITS):
    """The tiled command stream of one board frame: ``scene`` (a built-in
    scene's name or a scene file) built for :data:`BOARD_FRAME` and turned
    ``spin`` degrees about its vertical axis
    (:func:`~hshade.model.scene.get_scene`), in ``mode``, in the module's
    default tiles. A flat scene (square10, fill) cannot be turned: a
    :class:`~hshade.model.scene.SceneError` if ``spin`` is not 0."""
    built = get_scene(scene, BOARD_FRAME, spin=spin)
    *_, commands = prepare_tiles(built, mode, size=BOARD_FRAME, tile=DEFAULT_TILE,
                                 subpixel_bits=subpixel_bits)
    return commands


@dataclass(frozen=True)
class BoardFrame:
    """One frame as it goes to the board: the degrees its scene is turned
    (0 to 360) and its packets (:func:`frame_packets`)."""
    turn: float
    packets: tuple

    @property
    def stream(self):
        """The frame's bytes on the line."""
        return b"".join(self.packets)


def _board_frame(scene, mode, turn, subpixel_bits):
    commands = board_frame_commands(scene, mode, spin=turn, subpixel_bits=subpixel_bits)
    return BoardFrame(turn, tuple(frame_packets(commands, subpixel_bits=subpixel_bits)))


def board_frames(scene, mode, *, frames=1, spin=0.0, subpixel_bits=_SUBPIXEL_BITS):
    """An iterator of ``frames`` :class:`BoardFrame`: frame k (from 0) turned
    k x ``spin`` degrees. The first frame, and the first turned one, are made
    before this returns, so that a scene that cannot be made or turned is
    refused before a frame is sent; the others are made as they are taken
    (a frame is drawn again only when it turns)."""
    if frames < 1:
        raise ValueError(f"frames must be 1 or more, not {frames}")
    made = [_board_frame(scene, mode, 0.0, subpixel_bits)]
    if spin and frames > 1:
        made.append(_board_frame(scene, mode, spin % 360.0, subpixel_bits))
    return _more_frames(made, scene, mode, frames, spin, subpixel_bits)


def _more_frames(made, scene, mode, frames, spin, subpixel_bits):
    for k in range(frames):
        if not spin:
            yield made[0]
        elif k < len(made):
            yield made[k]
        else:
            yield _board_frame(scene, mode, (k * spin) % 360.0, subpixel_bits)


# -- the status --------------------------------------------------------------

def status_request():
    """The bytes of a STATUS packet: the board answers with a STATUS_REPLY."""
    return packet_bytes(PacketType.STATUS)


def _name(port):
    """The port as the user gave it, for a message."""
    return getattr(port, "name", None) or getattr(port, "port", None) or "the serial port"


def _status_in(line, port):
    """The status dict of the first STATUS_REPLY in the bytes ``line``, or
    None. A reply of the wrong length is a board built with other fields:
    a :class:`BoardError`, rather than waiting out a reply that never fits."""
    for packet in parse_packets(line):
        if isinstance(packet, PacketError) or packet[0] != PacketType.STATUS_REPLY:
            continue
        words = packet[1]
        if len(words) != len(BOARD_STATUS_FIELDS):
            raise BoardError(f"the board on {_name(port)} sent a status of {len(words)} words, "
                             f"not {len(BOARD_STATUS_FIELDS)} ({', '.join(BOARD_STATUS_FIELDS)}): "
                             f"is it running this build?")
        return dict(zip(BOARD_STATUS_FIELDS, words))
    return None


def reply_status(line):
    """The fields of the first STATUS_REPLY in the bytes ``line`` (name ->
    value), or None if there is none."""
    return _status_in(line, "the board")


def read_status(port, *, timeout=STATUS_TIMEOUT):
    """Read ``port`` until a STATUS_REPLY parses: its fields, name -> value
    (:data:`BOARD_STATUS_FIELDS`). Other packets and stray bytes are passed
    over. A :class:`BoardTimeout` if none has come in ``timeout`` seconds.
    The port must have a read timeout (:func:`open_port` gives it one) so
    that a read returns to look at the deadline."""
    deadline = time.monotonic() + timeout
    line, got = b"", 0
    while True:
        status = _status_in(line, port)
        if status is not None:
            return status
        # only the packet that may still be arriving is kept: the bytes
        # before its flag are parsed already
        line = line[line.rfind(FLAG):] if FLAG in line else b""
        if time.monotonic() >= deadline:
            raise BoardTimeout(f"no status reply from the board on {_name(port)} in "
                               f"{timeout:g} s ({got} bytes came back, none a status reply): "
                               f"is it connected and running the board top?")
        try:
            chunk = port.read(max(1, port.in_waiting))
        except serial.SerialException as exc:
            raise BoardError(f"cannot read from {_name(port)}: {_reason(exc)}") from None
        got += len(chunk)
        line += chunk


def send_frame(port, stream, *, status=True, timeout=STATUS_TIMEOUT):
    """Write one frame's bytes (``stream``: :func:`frame_stream`, or a
    :class:`BoardFrame`'s) to ``port``; then, with ``status``, ask for the
    board's status and return it (:func:`read_status`), else None."""
    try:
        port.write(stream)
        if status:
            port.write(status_request())
        # the wait for the reply starts once everything is on the line
        port.flush()
    except serial.SerialException as exc:
        raise BoardError(f"cannot write to {_name(port)}: {_reason(exc)}") from None
    return read_status(port, timeout=timeout) if status else None


def send_frames(port, frames, *, status=True, timeout=STATUS_TIMEOUT):
    """:func:`send_frame` of each of ``frames`` (bytes, or
    :class:`BoardFrame`), one after the other: the board's status after each
    (None each without ``status``)."""
    return [send_frame(port, getattr(frame, "stream", frame), status=status, timeout=timeout)
            for frame in frames]


# -- the port ----------------------------------------------------------------

#: What to try when a port cannot be opened, by errno.
_HINTS = {errno.ENOENT: "is the board plugged in?",
          errno.EACCES: "is your user in the group that owns it (dialout, uucp)?"}


def _reason(exc):
    """Why pyserial failed, in a few words: the system's reason for its
    errno, else its message's last clause without pyserial's ``[Errno N]``."""
    code = getattr(exc, "errno", None)
    if code:
        reason = os.strerror(code)
        return f"{reason} ({_HINTS[code]})" if code in _HINTS else reason
    text = re.sub(r"\[Errno \d+\]\s*", "", str(exc)).strip()
    return text.rsplit(": ", 1)[-1] or type(exc).__name__


def open_port(url_or_device, *, baud=BAUD, timeout=READ_TIMEOUT):
    """The open serial port ``url_or_device`` (a device or a pyserial URL)
    at ``baud``, 8N1, each read waiting at most ``timeout`` seconds, with any
    bytes left from before thrown away (they could be an old status reply).
    A :class:`BoardError` naming the port if it cannot be opened."""
    try:
        port = serial.serial_for_url(url_or_device, baudrate=baud, timeout=timeout)
    except (serial.SerialException, ValueError) as exc:
        raise BoardError(f"cannot open the serial port {url_or_device}: {_reason(exc)}") from None
    port.reset_input_buffer()
    return port
