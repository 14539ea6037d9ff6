"""The whole board system through Verilator, from the bytes on the serial
line to the picture on the monitor: the decoded screen equals the model's
frame (RGB565, doubled) in every pixel, the video timing is 640 x 480 at
60 Hz, a packet hit by a flipped bit or a dropped byte is counted and
dropped and the next frame is drawn whole, and the built-in picture shows
with nothing attached; the system's Verilog is lint-clean. A frame of the
sphere is 13 KB on the line, 3.2 M core cycles at 25 a bit, and a video
frame 0.84 M: about half a minute each."""

import pytest

from hshade.formats.board import BOARD_STATUS_FIELDS, PacketError, PacketType, parse_packets
from hshade.sim.board.link import board_frame_commands, frame_packets, status_request
from hshade.sim.board.screen import (board_verilog, check_screen, model_frame,
                                     simulate_board, simulate_scene)
from hshade.sim.flow.verilog import lint


def _status(run):
    """The status reply the board sent, name -> value."""
    replies = [p for p in parse_packets(run.reply)
               if not isinstance(p, PacketError) and p[0] == PacketType.STATUS_REPLY]
    assert len(replies) == 1, parse_packets(run.reply)
    return dict(zip(BOARD_STATUS_FIELDS, replies[0][1]))


def _assert_shows(check):
    first = check.first_mismatch()
    assert first is None, (f"{check.mismatches} screen pixels differ from the model's; the "
                           f"first at (x, y, shown, expected) {first}")


def _flip(packet, offset, bit):
    out = bytearray(packet)
    out[offset] ^= 1 << bit
    return bytes(out)


def _drop(packet, offset):
    return packet[:offset] + packet[offset + 1:]


def test_a_bad_packet_is_dropped_and_the_next_frame_drawn_whole():
    commands = board_frame_commands("sphere", "phong")
    packets = frame_packets(commands)
    # frame 1: a flipped bit in packet 3's payload and a byte dropped from
    # packet 6; frame 2 sent whole
    hit = list(packets)
    hit[3] = _flip(hit[3], 40, 2)
    hit[6] = _drop(hit[6], 100)
    bad = [p for p in parse_packets(b"".join(hit)) if isinstance(p, PacketError)]
    assert len(bad) == 2
    run = simulate_board(b"".join(hit) + b"".join(packets), frames=2, tail=status_request())
    _assert_shows(check_screen(run, model_frame(commands)))
    status = _status(run)
    assert status["bad_packets"] == 2 and status["frames"] == 2
    # (the STATUS request is a good packet too)
    assert status["packets"] == 2 * len(packets) - 2 + 1 and status["lost_bytes"] == 0
    assert status["cmd_errors"] == 0


def test_the_built_in_picture_shows_with_nothing_attached():
    run, check = simulate_scene("sphere", "phong", rom=True)
    _assert_shows(check)
    assert _status(run)["frames"] == 1


@pytest.mark.slow
@pytest.mark.parametrize("scene, mode", [("sphere", "phong"), ("sphere", "htest"),
                                         ("torus", "phong"), ("torus", "htest")])
def test_the_screen_is_the_model_frame(scene, mode):
    run, check = simulate_scene(scene, mode)
    _assert_shows(check)
    status = _status(run)
    assert status["frames"] == 1 and status["bad_packets"] == 0


def test_the_board_verilog_is_lint_clean(tmp_path):
    path = tmp_path / "board.v"
    path.write_text(board_verilog())
    ok, messages = lint(path, top="board")
    assert ok, messages
