"""``board``: the ULX3S board system. ``board build`` makes its bitstream,
``board send`` streams a scene's frames to the board over its serial line
and prints the board's status after each, ``board sim`` runs the whole
board system through Verilator to the decoded screen. Each subcommand is one ``_register_*`` function here;
the work is in :mod:`hshade.sim.board`."""

import contextlib
import functools
import json
import math
import os
import sys
import time

from ...formats import MODE_NAMES
from ...formats.board import BAUD, BOARD_STATUS_FIELDS, CORE_HZ, FB_HEIGHT, FB_WIDTH
from ...hdl.board.system import BoardSystem
from ..board.build import BOARDS, BoardFitError, build_board, check_board
from ..board.link import (STATUS_TIMEOUT, BoardError, board_frame_commands, board_frames,
                          frame_stream, open_port, reply_status, send_frame)
from ..board.screen import simulate_scene
from ..host.images import save_png
from .common import Parser, UsageError, check_int, check_output, save

#: The most ``--frames``: a day of frames at 60 a second, far beyond a
#: demonstration, short of a run that never ends by mistake.
MAX_FRAMES = 60 * 60 * 60 * 24
#: The longest ``--timeout``, in seconds.
MAX_TIMEOUT = 60.0

#: How the status fields read in a line, where the name alone is unclear.
_LABELS = {"frames": "frames shown", "packets": "good packets", "cmd_errors": "command errors"}


def register(sub):
    """Add ``board`` and its subcommands to ``sub``."""
    board = sub.add_parser("board", help="the ULX3S board: send it frames over its serial line")
    group = board.add_subparsers(dest="board_command", metavar="SUBCOMMAND",
                                 parser_class=Parser)
    group.required = True
    _register_send(group)
    _register_build(group)
    _register_sim(group)


def _board_errors(handler):
    """``handler``, a board's failure (its port, its silence) being the
    user's: one line, exit code 2."""
    @functools.wraps(handler)
    def run(args):
        try:
            return handler(args)
        except BoardError as exc:
            raise UsageError(str(exc)) from None
    return run


# -- send ---------------------------------------------------------------------

def _register_send(group):
    send = group.add_parser(
        "send", help=f"stream a scene's frames ({FB_WIDTH}x{FB_HEIGHT}) to the board and "
                     f"print its status after each")
    send.add_argument("--port", required=True, metavar="PORT",
                      help=f"the board's serial port: a device (/dev/ttyUSB0, COM3) or a "
                           f"pyserial URL (socket://HOST:PORT, rfc2217://HOST:PORT); "
                           f"{BAUD:,} baud 8N1")
    send.add_argument("--scene", required=True,
                      help="square10, fill, sphere, torus, cube, or a .json/.toml scene file")
    send.add_argument("--mode", required=True, choices=list(MODE_NAMES.values()))
    send.add_argument("--spin", type=float, default=0.0, metavar="DEG",
                      help="turn the scene DEG degrees further each frame, about its vertical "
                           "axis (a mesh scene: sphere, torus, cube or a scene file)")
    send.add_argument("--frames", type=int, default=1, metavar="N",
                      help=f"frames to send (1 to {MAX_FRAMES:,}; default 1)")
    send.add_argument("--timeout", type=float, default=STATUS_TIMEOUT, metavar="SECONDS",
                      help=f"how long the board has to answer each status request (default "
                           f"{STATUS_TIMEOUT:g}, at most {MAX_TIMEOUT:g})")
    send.add_argument("--json", action="store_true")
    send.set_defaults(func=_board_errors(_cmd_send))


def _check_send(args):
    check_int("--frames", args.frames, 1, MAX_FRAMES)
    if not math.isfinite(args.spin):
        raise UsageError(f"--spin must be a finite angle in degrees, not {args.spin:g}")
    if not (math.isfinite(args.timeout) and 0 < args.timeout <= MAX_TIMEOUT):
        raise UsageError(f"--timeout must be more than 0 and at most {MAX_TIMEOUT:g} seconds, "
                         f"not {args.timeout:g}")


def _cmd_send(args):
    _check_send(args)
    # the scene is built (or refused) before the port is opened
    frames = board_frames(args.scene, args.mode, frames=args.frames, spin=args.spin)
    rows = []
    with contextlib.closing(open_port(args.port)) as port:
        for k, frame in enumerate(frames, 1):
            status = send_frame(port, frame.stream, timeout=args.timeout)
            rows.append({"frame": k, "turn_deg": frame.turn, "packets": len(frame.packets),
                         "bytes": len(frame.stream), "status": status})
            if not args.json:
                print(_format_row(rows[-1], args.frames), flush=True)
    if args.json:
        print(json.dumps({"port": args.port, "scene": args.scene, "mode": args.mode,
                          "spin_deg": args.spin, "size": [FB_WIDTH, FB_HEIGHT],
                          "frames": rows}, indent=2, allow_nan=False))


def _format_row(row, frames):
    """One frame's line: what was sent, then the board's status."""
    status = ", ".join(f"{_LABELS.get(name, name.replace('_', ' '))} {row['status'][name]}"
                       for name in BOARD_STATUS_FIELDS)
    return (f"frame {row['frame']}/{frames} (turned {row['turn_deg']:g} degrees; "
            f"{row['packets']} packets, {row['bytes']} bytes): {status}")


# -- build --------------------------------------------------------------------

def _register_build(group):
    build = group.add_parser(
        "build", help="synthesize, place and route the board system and write its bitstream")
    build.add_argument("--board", default="ulx3s-85f", metavar="BOARD",
                       help=f"the board: {', '.join(BOARDS)} (default ulx3s-85f; the smaller "
                            f"ones cannot hold the frame buffer)")
    build.add_argument("--scene", default="sphere",
                       help="the built-in picture, shown with nothing attached (default sphere)")
    build.add_argument("--mode", default="phong", choices=list(MODE_NAMES.values()))
    build.add_argument("-o", "--output", default="hshade.bit", metavar="FILE",
                       help="the bitstream (default hshade.bit)")
    build.add_argument("--seeds", default="1", metavar="LIST",
                       help="placer seeds, e.g. 1,2 (the bitstream is the first's; default 1)")
    build.add_argument("--folder", default="build/board", metavar="DIR",
                       help="the build folder, under the working directory (default build/board)")
    build.add_argument("--json", action="store_true")
    build.set_defaults(func=_cmd_build)


def _seeds(text):
    try:
        seeds = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        seeds = []
    if not seeds or any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise UsageError(f"--seeds wants distinct non-negative integers such as 1,2, not {text!r}")
    return seeds


def _check_build(args):
    seeds = _seeds(args.seeds)
    try:
        check_board(args.board)
    except BoardFitError as exc:
        raise UsageError(str(exc)) from None
    folder = os.path.abspath(args.folder)
    if os.path.relpath(folder, os.getcwd()).startswith(os.pardir):
        raise UsageError(f"--folder must be under the working directory (the YoWASP tools see "
                         f"only that tree), not {args.folder}")
    check_output("-o", args.output)
    return seeds


def _cmd_build(args):
    seeds = _check_build(args)
    rom = frame_stream(board_frame_commands(args.scene, args.mode))
    system = BoardSystem(rom=rom)
    start = time.monotonic()
    result = build_board(args.board, system, seeds=seeds, output=args.output,
                         folder=os.path.relpath(os.path.abspath(args.folder)))
    result.update(scene=args.scene, mode=args.mode, rom_bytes=len(rom),
                  seconds=round(time.monotonic() - start, 1))
    if args.json:
        print(json.dumps(result, indent=2, allow_nan=False))
    else:
        print(_format_build(result))
    if not result["seeds"][0]["met"]:
        _fail(f"the clocks of seed {seeds[0]} are not met: the bitstream {args.output} "
              f"may not work")


def _format_build(result):
    lines = [f"{result['board']}: built-in picture {result['scene']} {result['mode']} "
             f"({result['rom_bytes']:,} bytes); synthesis {result['synth_seconds']:.0f} s"]
    for run in result["seeds"]:
        clocks = ", ".join(f"{name} {c['achieved_mhz']:.1f} MHz (needs {c['constraint_mhz']:g}"
                           f"{'' if c['met'] else ', NOT MET'})"
                           for name, c in sorted(run["clocks"].items()))
        lines.append(f"  seed {run['seed']}: {clocks}; {run['lut4']:,} LUT4, {run['ff']:,} FF, "
                     f"{run['dsp']} DSP, {run['bram']} of {run['bram_available']} BRAM; "
                     f"place and route {run['pnr_seconds']:.0f} s")
    lines.append(f"bitstream: {result['bitstream']} (seed {result['seeds'][0]['seed']}); "
                 f"{result['seconds']:.0f} s in all")
    return "\n".join(lines)


# -- sim ----------------------------------------------------------------------

def _register_sim(group):
    sim = group.add_parser(
        "sim", help="the whole board system through Verilator: the serial bytes in, the "
                    "TMDS symbols decoded into the screen a monitor would show")
    sim.add_argument("--scene", required=True,
                     help="square10, fill, sphere, torus, cube, or a .json/.toml scene file")
    sim.add_argument("--mode", required=True, choices=list(MODE_NAMES.values()))
    sim.add_argument("--spin", type=float, default=0.0, metavar="DEG",
                     help="the scene turned DEG degrees about its vertical axis")
    sim.add_argument("--rom", action="store_true",
                     help="bake the frame into the ROM (the built-in picture) and send nothing")
    sim.add_argument("-o", "--output", metavar="FILE.png",
                     help="write the decoded 640x480 screen as a PNG")
    sim.add_argument("--json", action="store_true")
    sim.set_defaults(func=_cmd_sim)


def _cmd_sim(args):
    if not math.isfinite(args.spin):
        raise UsageError(f"--spin must be a finite angle in degrees, not {args.spin:g}")
    if args.output:
        check_output("-o", args.output)
    start = time.monotonic()
    run, check = simulate_scene(args.scene, args.mode, spin=args.spin, rom=args.rom)
    if args.output:
        save(args.output, lambda path: save_png(check.screen.picture, path))
    status = reply_status(run.reply)
    row = {"scene": args.scene, "mode": args.mode, "spin_deg": args.spin, "rom": args.rom,
           "core_cycles": run.cycles, "shown_at_cycle": run.shown_at,
           "timing": {k: getattr(check.screen, k) for k in _TIMING},
           "pixels": int(check.differ.size), "mismatches": check.mismatches,
           "status": status, "seconds": round(time.monotonic() - start, 1)}
    print(json.dumps(row, indent=2, allow_nan=False) if args.json else _format_sim(row))
    first = check.first_mismatch()
    if first is not None:
        _fail(f"{check.mismatches} screen pixels differ from the model's frame; the first "
              f"at x {first[0]}, y {first[1]}: shown {first[2]}, expected {first[3]}")


_TIMING = ("h_active", "v_active", "h_total", "v_total", "h_sync_start", "h_sync",
           "v_sync_start", "v_sync")


def _format_sim(row):
    t = row["timing"]
    status = row["status"] or {}
    return "\n".join([
        f"{row['scene']} {row['mode']}{' (ROM)' if row['rom'] else ''}: "
        f"{row['core_cycles']:,} core cycles ({row['core_cycles'] / CORE_HZ * 1e3:.1f} ms at "
        f"{CORE_HZ / 1e6:g} MHz), the frame shown at cycle {row['shown_at_cycle']:,}",
        f"  video: {t['h_active']}x{t['v_active']} of {t['h_total']}x{t['v_total']}, "
        f"hsync {t['h_sync_start']}+{t['h_sync']}, vsync {t['v_sync_start']}+{t['v_sync']}",
        f"  screen against the model: {row['mismatches']} of {row['pixels']:,} pixels differ",
        "  board status: " + ", ".join(f"{k} {v}" for k, v in status.items()),
        f"  {row['seconds']:.0f} s"])


def _fail(message):
    """A result that is not what it should be (a clock not met, a screen
    that is not the model's): one line on stderr and exit code 1."""
    print(f"hshade: {message}", file=sys.stderr)
    raise SystemExit(1)
