"""The board's host side (:mod:`hshade.sim.board.link`, ``hshade board
send``): a frame's packets carry its command words, whole commands to a
packet; they reach the line as they are (``loop://``); the status is asked
for and read back from a fake board, and a board that does not answer, or
a port that is not there, is one line and exit code 2. Also the scenes'
``spin``, the turn about the vertical axis the frames are made with."""

import json
import threading
import time

import numpy as np
import pytest
import serial

from hshade.formats.board import (BAUD, BOARD_STATUS_FIELDS, FB_HEIGHT, FB_WIDTH,
                                  MAX_PACKET_WORDS, PacketError, PacketType, packet_bytes,
                                  parse_packets)
from hshade.hdl.shader import Op
from hshade.model.scene import SceneError, builtin_scene, get_scene
from hshade.sim.board import link
from hshade.sim.board.link import (BoardError, BoardTimeout, board_frame_commands, board_frames,
                                   frame_packets, frame_stream, open_port, read_status,
                                   send_frame, send_frames, status_request)
from hshade.sim.host.commands import DEFAULT_TILE
from hshade.sim.host.words import command_words, commands_of, from_words, to_words

from test_cli import assert_refused, forbid, run_cli


class FakeBoard:
    """A serial port with a board behind it: it keeps what is written and
    answers each STATUS packet with a STATUS_REPLY (frames: the SHOW
    packets so far; packets: the good ones; fragments: a number per
    reply), after ``noise`` (bytes a reader must pass over). ``silent``:
    it never answers. ``reply_words``: how many words its replies carry."""

    def __init__(self, *, silent=False, noise=b"", reply_words=len(BOARD_STATUS_FIELDS)):
        self.name = "fake://board"
        self.timeout = 0.01
        self.written = bytearray()
        self.out = bytearray()
        self.silent, self.noise, self.reply_words = silent, noise, reply_words
        self.replies = 0
        self.closed = False

    def write(self, data):
        self.written += data
        for packet in parse_packets(data):
            if not isinstance(packet, PacketError) and packet[0] == PacketType.STATUS:
                self._answer()
        return len(data)

    def _answer(self):
        if self.silent:
            return
        self.replies += 1
        packets = parse_packets(self.written)
        status = {name: 0 for name in BOARD_STATUS_FIELDS}
        status.update(frames=sum(1 for p in packets if p[0] == PacketType.SHOW),
                      packets=sum(1 for p in packets if not isinstance(p, PacketError)),
                      fragments=1000 + self.replies)
        words = [status[name] for name in BOARD_STATUS_FIELDS][:self.reply_words]
        self.out += self.noise + packet_bytes(PacketType.STATUS_REPLY, words)

    @property
    def in_waiting(self):
        return len(self.out)

    def read(self, size=1):
        if not self.out:
            time.sleep(self.timeout)
        chunk, self.out[:] = bytes(self.out[:size]), self.out[size:]
        return chunk

    def flush(self):
        pass

    def reset_input_buffer(self):
        self.out.clear()

    def close(self):
        self.closed = True

    def frames(self):
        """The bytes of each frame's commands: those written before each
        SHOW packet, after the status request before it (a flag starts only
        a packet, so these packets' bytes cannot appear inside another)."""
        pieces = bytes(self.written).split(packet_bytes(PacketType.SHOW))[:-1]
        return [piece.removeprefix(status_request()) for piece in pieces]


def _packets(data):
    """``parse_packets`` of ``data``, every packet good."""
    packets = parse_packets(data)
    assert not any(isinstance(p, PacketError) for p in packets), packets
    return packets


# -- frames as packets --------------------------------------------------------

@pytest.mark.parametrize("scene,mode,bits", [("torus", "htest", 0), ("sphere", "phong", 4),
                                             ("square10", "gouraud", 0), ("cube", "flat", 2)])
def test_a_frame_is_whole_commands_in_packets_then_show(scene, mode, bits):
    """The packets' words are the command words in order, each packet whole
    commands of at most MAX_PACKET_WORDS words, filled greedily (the next
    command would not have fitted), and a SHOW last."""
    commands = board_frame_commands(scene, mode, subpixel_bits=bits)
    packets = [_packets(p) for p in frame_packets(commands, subpixel_bits=bits)]
    assert all(len(p) == 1 for p in packets)
    kinds = [p[0][0] for p in packets]
    words = [p[0][1] for p in packets]
    assert kinds == [PacketType.COMMANDS] * (len(packets) - 1) + [PacketType.SHOW]
    assert words[-1] == [] and len(packets) > 2
    assert [w for ws in words for w in ws] == to_words(commands, subpixel_bits=bits)
    per_packet = [from_words(ws, subpixel_bits=bits) for ws in words[:-1]]
    assert [c for cs in per_packet for c in cs] == from_words(
        to_words(commands, subpixel_bits=bits), subpixel_bits=bits)
    for k, ws in enumerate(words[:-1]):
        assert 0 < len(ws) <= MAX_PACKET_WORDS
        if k + 1 < len(words) - 1:
            following = command_words(per_packet[k + 1][0], subpixel_bits=bits)
            assert len(ws) + len(following) > MAX_PACKET_WORDS
    assert frame_stream(commands, subpixel_bits=bits) == b"".join(
        frame_packets(commands, subpixel_bits=bits))


def test_a_frame_of_words_is_the_frame_of_its_commands():
    commands = board_frame_commands("sphere", "htest")
    assert frame_packets(to_words(commands)) == frame_packets(commands)
    assert commands_of(to_words(commands)) == from_words(to_words(commands))


def test_a_frame_without_commands_is_one_show():
    assert frame_packets([]) == [packet_bytes(PacketType.SHOW)]


def test_a_board_frame_is_the_frame_buffer_in_the_module_s_tiles():
    """A CLEAR at each tile of the module's default tile over 320 x 240,
    and a READ_OUT for each."""
    commands = board_frame_commands("fill", "phong")
    width, height = DEFAULT_TILE
    origins = [(c["body"]["clear"]["x"], c["body"]["clear"]["y"]) for c in commands
               if Op(c["op"]) == Op.CLEAR]
    assert sorted(origins) == [(x, y) for x in range(0, FB_WIDTH, width)
                               for y in range(0, FB_HEIGHT, height)]
    assert sum(Op(c["op"]) == Op.READ_OUT for c in commands) == len(origins)
    assert Op(commands[0]["op"]) == Op.CONFIG


def test_the_frames_turn_frame_after_frame():
    frames = list(board_frames("torus", "htest", frames=4, spin=100.0))
    assert [f.turn for f in frames] == [0.0, 100.0, 200.0, 300.0]
    assert len({f.stream for f in frames}) == 4
    again = list(board_frames("torus", "htest", frames=3))
    assert [f.turn for f in again] == [0.0] * 3 and again[0].stream == frames[0].stream
    assert len({f.stream for f in again}) == 1
    assert next(iter(board_frames("torus", "htest", spin=-30.0, frames=2))).turn == 0.0
    assert list(board_frames("torus", "htest", spin=-30.0, frames=2))[1].turn == 330.0


def test_a_flat_scene_is_refused_a_turn_before_a_frame_is_taken():
    with pytest.raises(SceneError, match="square10"):
        board_frames("square10", "htest", frames=2, spin=5.0)
    assert len(list(board_frames("square10", "htest", frames=1, spin=5.0))) == 1


# -- the line -----------------------------------------------------------------

def _drain(port, count, into):
    """Read ``count`` bytes from ``port`` into ``into`` (a thread: loop://
    holds 4 kB unread, and a frame is more)."""
    deadline = time.monotonic() + 30
    while len(into) < count and time.monotonic() < deadline:
        into += port.read(count - len(into))


def test_the_bytes_on_a_loop_port_are_the_framed_word_stream():
    commands = board_frame_commands("torus", "htest")
    stream = frame_stream(commands)
    assert len(stream) > 4096
    port = open_port("loop://")
    assert port.baudrate == BAUD
    seen = bytearray()
    reader = threading.Thread(target=_drain, args=(port, len(stream), seen))
    reader.start()
    assert send_frame(port, stream, status=False) is None
    reader.join()
    port.close()
    assert bytes(seen) == stream
    packets = _packets(seen)       # each CRC checked
    assert [w for _, ws in packets for w in ws] == to_words(commands)
    assert all(len(ws) <= MAX_PACKET_WORDS for _, ws in packets)
    assert packets[-1] == (PacketType.SHOW, [])


def test_a_loop_port_echoes_the_request_but_never_a_reply():
    port = open_port("loop://")
    port.write(status_request())
    start = time.monotonic()
    with pytest.raises(BoardTimeout, match="no status reply from the board on loop://") as caught:
        read_status(port, timeout=0.2)
    assert 0.2 <= time.monotonic() - start < 2
    assert isinstance(caught.value, OSError) and "\n" not in str(caught.value)
    assert "came back" in str(caught.value)
    port.close()


def test_send_reads_the_status_after_each_frame():
    board = FakeBoard(noise=b"\x00\x11\x7e\x05\x7e")     # a stray byte, a broken packet
    frames = [f.stream for f in board_frames("sphere", "htest", frames=2, spin=20.0)]
    statuses = send_frames(board, frames)
    assert [s["frames"] for s in statuses] == [1, 2]
    assert [s["fragments"] for s in statuses] == [1001, 1002]
    assert all(list(s) == list(BOARD_STATUS_FIELDS) for s in statuses)
    assert bytes(board.written) == frames[0] + status_request() + frames[1] + status_request()
    assert send_frames(board, frames[:1], status=False) == [None]


def test_a_status_of_other_fields_is_refused_at_once():
    board = FakeBoard(reply_words=len(BOARD_STATUS_FIELDS) - 1)
    start = time.monotonic()
    with pytest.raises(BoardError, match="is it running this build"):
        send_frame(board, frame_stream([]), timeout=5)
    assert time.monotonic() - start < 2


def test_a_missing_port_is_one_line_naming_it():
    with pytest.raises(BoardError) as caught:
        open_port("/dev/does-not-exist")
    assert "/dev/does-not-exist" in str(caught.value) and "\n" not in str(caught.value)
    with pytest.raises(BoardError, match="nope://x"):
        open_port("nope://x")


# -- hshade board send ---------------------------------------------------------

@pytest.fixture
def board(monkeypatch):
    """A fake board behind every port ``hshade board send`` opens."""
    fake = FakeBoard()
    opened = []

    def serial_for_url(url, **options):
        opened.append((url, options))
        return fake
    monkeypatch.setattr(serial, "serial_for_url", serial_for_url)
    fake.opened = opened
    return fake


def test_send_prints_a_line_per_frame(board):
    code, out, err = run_cli("board", "send", "--port", "/dev/ttyUSB7", "--scene", "torus",
                             "--mode", "htest", "--frames", "3")
    assert code == 0, err
    lines = out.splitlines()
    assert len(lines) == 3 and lines[0].startswith("frame 1/3 (turned 0 degrees; ")
    assert "frames shown 1," in lines[0] and "frames shown 3," in lines[2]
    for words in ("bad packets 0", "lost bytes 0", "fragments 1001", "command errors 0"):
        assert words in lines[0]
    assert board.opened == [("/dev/ttyUSB7", {"baudrate": BAUD, "timeout": link.READ_TIMEOUT})]
    assert board.closed and len(set(board.frames())) == 1


def test_send_spin_turns_each_frame_further(board):
    code, out, err = run_cli("board", "send", "--port", "p", "--scene", "cube", "--mode", "flat",
                             "--spin", "15", "--frames", "3")
    assert code == 0, err
    lines = out.splitlines()
    assert len(lines) == 3
    for deg, line in zip((0, 15, 30), lines):
        assert f"(turned {deg} degrees;" in line
    frames = board.frames()
    assert len(frames) == 3 and len(set(frames)) == 3


def test_send_json(board):
    code, out, err = run_cli("board", "send", "--port", "p", "--scene", "sphere", "--mode",
                             "phong", "--spin", "-10", "--frames", "2", "--json")
    assert code == 0, err
    report = json.loads(out)
    assert report["size"] == [FB_WIDTH, FB_HEIGHT] and report["spin_deg"] == -10
    assert [row["turn_deg"] for row in report["frames"]] == [0, 350]
    assert [row["status"]["frames"] for row in report["frames"]] == [1, 2]
    assert all(set(row) == {"frame", "turn_deg", "packets", "bytes", "status"}
               for row in report["frames"])
    assert sum(row["bytes"] for row in report["frames"]) + 2 * len(status_request()) == len(
        board.written)


def test_send_to_a_missing_port_is_refused():
    assert_refused(run_cli("board", "send", "--port", "/dev/does-not-exist", "--scene", "torus",
                           "--mode", "htest"), "/dev/does-not-exist", "cannot open")


def test_send_to_a_silent_board_is_refused(monkeypatch):
    silent = FakeBoard(silent=True)
    monkeypatch.setattr(serial, "serial_for_url", lambda url, **options: silent)
    start = time.monotonic()
    assert_refused(run_cli("board", "send", "--port", "/dev/ttyUSB9", "--scene", "fill",
                           "--mode", "htest", "--timeout", "0.2"),
                   "no status reply", "fake://board")
    assert time.monotonic() - start < 5 and silent.closed


@pytest.mark.parametrize("args,words", [
    (["--frames", "0"], ["--frames", "0"]),
    (["--spin", "nan"], ["--spin", "nan"]),
    (["--timeout", "0"], ["--timeout", "0"]),
    (["--scene", "square10", "--spin", "5", "--frames", "2"], ["square10", "flat"]),
    (["--scene", "nosuch"], ["nosuch"]),
])
def test_send_refuses_before_opening_the_port(monkeypatch, args, words):
    forbid(monkeypatch, "serial.serial_for_url")
    base = {"--port": "p", "--scene": "torus", "--mode": "htest"}
    for flag, value in zip(args[::2], args[1::2]):
        base[flag] = value
    argv = [item for pair in base.items() for item in pair]
    assert_refused(run_cli("board", "send", *argv), *words)


def test_board_needs_a_subcommand():
    assert_refused(run_cli("board"), "SUBCOMMAND")


# -- turning a scene about its vertical axis --------------------------------------

def _same(a, b):
    for field in ("xy", "depth", "normals", "face"):
        np.testing.assert_array_equal(getattr(a.geometry, field), getattr(b.geometry, field))


def test_no_spin_is_the_scene_as_it_was():
    _same(get_scene("torus", 64, spin=0.0), get_scene("torus", 64))
    _same(builtin_scene("square10", 64, spin=0), builtin_scene("square10", 64))


def test_spin_adds_to_the_camera_s_azimuth(tmp_path):
    def scene_file(name, azimuth):
        path = tmp_path / f"{name}.toml"
        path.write_text(f'primitive = "torus"\nsize = 48\n[camera]\nazimuth = {azimuth}\n'
                        f'elevation = 40\n')
        return str(path)
    _same(get_scene(scene_file("a", 20), spin=15.0), get_scene(scene_file("b", 35)))
    turned = get_scene("torus", 48, spin=30.0)
    assert not np.array_equal(turned.geometry.xy, get_scene("torus", 48).geometry.xy)
    # a whole turn is the scene again, and the faces culled are culled afresh
    whole = get_scene("torus", 48, spin=360.0)
    assert len(whole.geometry) == len(get_scene("torus", 48).geometry)
    np.testing.assert_allclose(whole.geometry.xy, get_scene("torus", 48).geometry.xy, atol=1e-9)


@pytest.mark.parametrize("spin", [40.0, 90.0, 200.0])
def test_the_turn_is_about_the_vertical_axis(tmp_path, spin):
    """A cube seen level (elevation 0) and turned: its corners move
    sideways only (their screen rows stay), and two side faces face the
    viewer at every angle, four triangles (none lost to culling at the
    first angle)."""
    path = tmp_path / "cube.toml"
    path.write_text('primitive = "cube"\nsize = 64\n[camera]\nazimuth = 30\nelevation = 0\n')
    start, turned = get_scene(str(path)), get_scene(str(path), spin=spin)
    rows = [np.unique(np.round(s.geometry.xy[..., 1], 9)) for s in (start, turned)]
    np.testing.assert_array_equal(rows[0], rows[1])
    assert len(rows[0]) == 2 and len(start.geometry) == len(turned.geometry) == 4
    assert (spin % 90 == 0) == np.allclose(np.sort(start.geometry.xy[..., 0], axis=None),
                                           np.sort(turned.geometry.xy[..., 0], axis=None))


def test_what_cannot_be_turned_is_refused():
    with pytest.raises(SceneError, match="fill"):
        get_scene("fill", 64, spin=1.0)
    with pytest.raises(ValueError, match="projected"):
        get_scene(get_scene("torus", 32), spin=1.0)
