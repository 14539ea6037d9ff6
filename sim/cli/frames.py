"""The commands that draw frames: ``render`` (a PNG), ``figure`` (the
paper's Figure 1), ``report`` (cycles per polygon) and ``tiles`` (what
tiling costs)."""

import json

from ...formats import MODE_NAMES
from ...model.scene import MAX_FRAME, MIN_SIZE, get_scene
from .. import render
from ..host.images import figure, save_png
from ..studies import tilecost
from .common import (MAX_MHZ, UsageError, add_frame_params, add_scene_args, check_int,
                     check_mhz, check_output, check_size, frame_params, frame_size, parse_tile,
                     save)

# The frames are drawn through their module (`render.run_frame`,
# `render.report`): the tests replace them there.

#: The largest ``--scale``: a 1024-pixel frame makes an 8192-pixel PNG.
MAX_SCALE = 8


def register(sub):
    """Add ``render``, ``figure``, ``report`` and ``tiles`` to ``sub``."""
    modes = list(MODE_NAMES.values())
    ren = sub.add_parser("render", help="render a scene to PNG")
    add_scene_args(ren, ["model", "rtl", "verilator"])
    ren.add_argument("--mode", required=True, choices=modes)
    ren.add_argument("-o", "--output", required=True, metavar="FILE")
    ren.add_argument("--vcd", metavar="FILE", help="waveform of the RTL run (engine rtl)")
    ren.add_argument("--scale", type=int, default=1,
                     help=f"pixels per frame pixel in the PNG (1 to {MAX_SCALE})")
    add_frame_params(ren)
    ren.set_defaults(func=_cmd_render)

    fig = sub.add_parser("figure", help="the paper's Figure 1: flat, Gouraud, Phong, H-test")
    fig.add_argument("--scene", default="sphere")
    fig.add_argument("--size", metavar="WxH", help="the frame, W x H pixels, or N for N x N")
    fig.add_argument("--engine", default="model", choices=["model", "rtl", "verilator"])
    fig.add_argument("-o", "--output", required=True, metavar="FILE")
    fig.set_defaults(func=_cmd_figure)

    rep = sub.add_parser("report", help="cycles per polygon, from a cycle-accurate run")
    add_scene_args(rep, ["rtl", "verilator"])
    rep.add_argument("--mode", required=True, choices=modes)
    rep.add_argument("--clock", type=float, default=68.9, metavar="MHZ",
                     help=f"clock for the rates (default 68.9, the paper's; at most "
                          f"{MAX_MHZ:g})")
    rep.add_argument("--json", action="store_true")
    add_frame_params(rep)
    rep.set_defaults(func=_cmd_report)

    til = sub.add_parser("tiles", help="what tiling costs: frame cycles in tiles of several "
                                       "sizes against one untiled module")
    til.add_argument("--scene", required=True,
                     help="square10, fill, sphere, torus, cube, or a .json/.toml scene file")
    til.add_argument("--mode", required=True, choices=modes)
    til.add_argument("--size", metavar="WxH", default="640x480",
                     help=f"the frame (default 640x480; {MIN_SIZE} to {MAX_FRAME} a side)")
    til.add_argument("--tile", action="append", metavar="TWxTH",
                     help="a tile size to measure (repeat it; default 32x32, 64x64, 128x128)")
    til.add_argument("--engine", default="verilator", choices=["verilator", "rtl"])
    til.add_argument("--json", action="store_true")
    til.set_defaults(func=_cmd_tiles)


# -- render, figure -------------------------------------------------------------

def _check_render(args):
    check_size(args.size)
    parse_tile(args.tile, args.engine)
    check_int("--scale", args.scale, 1, MAX_SCALE)
    if args.vcd is not None and args.engine != "rtl":
        raise UsageError(f"--vcd needs --engine rtl (the Amaranth simulator writes it), "
                         f"not {args.engine}")
    check_output("--vcd", args.vcd)
    check_output("-o", args.output)
    return frame_params(args.param)


def _cmd_render(args):
    bits, build = _check_render(args)
    frame = render.run_frame(args.scene, args.mode, args.engine, size=frame_size(args.size),
                             tile=parse_tile(args.tile, args.engine), vcd=args.vcd,
                             progress=True, subpixel_bits=bits, build=build)
    save(args.output, lambda p: save_png(frame.rgb, p, scale=args.scale))
    height, width = frame.rgb.shape[:2]
    count = 0 if frame.tiles is None else len(frame.tiles)
    tiles = "one viewport" if not count else f"{count} tile" + ("s" if count > 1 else "")
    print(f"wrote {args.output}: {args.scene}, {args.mode}, {args.engine}; "
          f"{len(frame.fragments)} fragments, {frame.phong_polygons} of {frame.polygons_sent} "
          f"polygons Phong; {width}x{height} in {tiles}")


def _cmd_figure(args):
    check_size(args.size)
    check_output("-o", args.output)
    panels = []
    for letter, mode in zip("abcd", ("flat", "gouraud", "phong", "htest")):
        frame = render.run_frame(args.scene, mode, args.engine, size=frame_size(args.size),
                                 progress=True)
        label = f"({letter}) {'H-test' if mode == 'htest' else mode.capitalize()}"
        if mode == "htest":
            label += f": {frame.phong_polygons}/{frame.polygons_sent} Phong"
        panels.append((label, frame.rgb))
    title = f"Figure 1: {args.scene}, {args.engine} engine"
    save(args.output, lambda p: figure(panels, p, title=title))
    print(f"wrote {args.output}")


# -- report ---------------------------------------------------------------------

def _cmd_report(args):
    size = frame_size(args.size)
    tile = parse_tile(args.tile, args.engine)
    check_mhz("--clock", args.clock)
    bits, build = frame_params(args.param)
    rep = render.report(args.scene, args.mode, args.engine, size=size, tile=tile,
                        clock_mhz=args.clock, progress=not args.json, subpixel_bits=bits,
                        build=build)
    if args.json:
        print(json.dumps(rep, indent=2, allow_nan=False))
    else:
        print(_format_report(rep))


def _format_report(rep):
    lines = [f"{'id':>5} {'mode':8} {'pixels':>6} {'setup':>6} {'cycles':>7}"]
    for row in rep["polygons"]:
        setup = "-" if row["setup_cycles"] is None else str(row["setup_cycles"])
        # a polygon without fragments: the Verilator engine cannot see its mode
        mode = row["mode"] or "-"
        lines.append(f"{row['id']:>5} {mode:8} {row['pixels']:>6} {setup:>6} "
                     f"{row['cycles']:>7}")
    cpp = rep["cycles_per_pixel"]
    lines += [
        "",
        f"scene {rep['scene']} ({rep['width']}x{rep['height']}), mode {rep['mode']}, "
        f"engine {rep['engine']}, build "
        + ", ".join(f"{key}={value}" for key, value in rep["build"].items()),
        f"tiles             {rep['tiles']} of {rep['tile'][0]}x{rep['tile'][1]}",
        _triangles_line(rep),
        f"total cycles      {rep['total_cycles']}",
        f"frame cycles      {rep['frame_cycles']} (read-out {rep['readout_cycles']})",
        f"pixels            {rep['pixels']}",
        f"cycles per pixel  {cpp:.3f}" if cpp else "cycles per pixel  -",
        _steady_line(rep["steady_cycles_per_pixel"]),
        f"Phong polygons    {rep['phong_polygons']} of {len(rep['polygons'])}",
    ]
    if "cycles_per_square" in rep:
        lines.append(f"cycles per square {rep['cycles_per_square']:.1f}  "
                     f"(paper: ~310 Gouraud, ~400 Phong)")
    if rep["polygons_per_s"]:
        lines.append(f"at {rep['clock_mhz']} MHz: {rep['polygons_per_s'] / 1e3:.1f} K polygons/s, "
                     f"{rep['pixels_per_s'] / 1e6:.2f} M pixels/s, "
                     f"{rep['frames_per_s']:.1f} frames/s")
    return "\n".join(lines)


def _triangles_line(rep):
    """The scene's triangles, the polygons clipping made of them where it
    changed their number, and how many were sent."""
    clipped = (f", {rep['pieces']} after clipping" if rep["pieces"] != rep["triangles"]
               else "")
    return (f"triangles         {rep['triangles']}{clipped} ({rep['triangles_sent']} sent to "
            f"the tiles)")


def _steady_line(steady):
    if steady is None:
        return "steady state      - (one polygon)"
    return f"steady state      {steady:.3f} cycles per pixel (the polygons after the first)"


# -- tiles ----------------------------------------------------------------------

def _cmd_tiles(args):
    size = frame_size(args.size)
    tiles = [parse_tile(text, args.engine)
             for text in (args.tile or ["32x32", "64x64", "128x128"])]
    get_scene(args.scene, size)          # a bad --scene or scene file, before the work
    cost = tilecost.tile_cost(args.scene, args.mode, size, tiles, engine=args.engine)
    print(json.dumps(cost, indent=2) if args.json else tilecost.format_cost(cost))
