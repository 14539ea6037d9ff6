"""The ``hshade`` command line.

Every error a user can cause (a bad flag value, parameter, scene file or
output path) ends with one line on stderr, naming the flag or file and the
value, and exit code 2, found before any work is done or any output
written. Anything else is a bug: its traceback and exit code 1.
"""

import argparse
import json
import math
import os
import re
import sys

import numpy as np

from ..model.scene import MAX_FRAME, MIN_SIZE, SceneError, get_scene
from .render import DEFAULT_TILE
from .flow.units import ParameterError


__all__ = ["main", "UsageError", "USER_ERRORS"]


class UsageError(Exception):
    """A problem with what the user asked for: one line, exit code 2."""


#: The errors a user can cause. Only these are reported as one line: a
#: ``ValueError`` or ``TypeError`` from anywhere else is a bug.
USER_ERRORS = (UsageError, SceneError, ParameterError)

#: The highest clock ``--freq`` and ``--clock`` take, in MHz: beyond any
#: FPGA these designs are placed on.
MAX_MHZ = 1000.0
#: The largest ``--scale``: a 1024-pixel frame makes an 8192-pixel PNG.
MAX_SCALE = 8
#: The most ``--runs`` of ``bench``: each is a full simulation per engine.
MAX_RUNS = 100
#: The most random triangles per viewport of ``accuracy --raster`` (the
#: default is 400; each is set up and walked by the model).
MAX_ACCURACY_COUNT = 100_000
#: nextpnr reads its ``--seed`` as a C ``int``.
MAX_SEED = 2 ** 31 - 1
#: The largest ``--tile`` side: a 1024 x 1024 tile's depth and colour
#: buffers are 5 MB, beyond the block RAM of the FPGAs the module is placed
#: on.
MAX_TILE = 1024

#: The reserved words of Verilog-2005 (IEEE 1364-2005, Annex B).
VERILOG_KEYWORDS = frozenset("""
    always and assign automatic begin buf bufif0 bufif1 case casex casez cell cmos config
    deassign default defparam design disable edge else end endcase endconfig endfunction
    endgenerate endmodule endprimitive endspecify endtable endtask event for force forever
    fork function generate genvar highz0 highz1 if ifnone incdir include initial inout input
    instance integer join large liblist library localparam macromodule medium module nand
    negedge nmos nor noshowcancelled not notif0 notif1 or output parameter pmos posedge
    primitive pull0 pull1 pulldown pullup pulsestyle_ondetect pulsestyle_onevent rcmos real
    realtime reg release repeat rnmos rpmos rtran rtranif0 rtranif1 scalared showcancelled
    signed small specify specparam strong0 strong1 supply0 supply1 table task time tran
    tranif0 tranif1 tri tri0 tri1 triand trior trireg unsigned use uwire vectored wait wand
    weak0 weak1 while wire wor xnor xor
""".split())


def _is_identifier(name):
    """A plain Verilog identifier (Yosys would write anything else as an
    escaped one, which every tool downstream must then quote)."""
    return (re.fullmatch(r"[A-Za-z_][A-Za-z0-9_$]*", name) is not None
            and name not in VERILOG_KEYWORDS)


# -- checks, each made before the command does any work ----------------------

def _sides(flag, text, lo, hi, what, forms="N or WxH (e.g. 640x480)"):
    """``N`` (N x N) or ``WxH`` as ``(W, H)``, each side lo..hi; a side is
    read as ``int()`` reads it, as a ``type=int`` flag's value is."""
    parts = text.lower().split("x")
    try:
        if len(parts) > 2:
            raise ValueError(text)
        width, height = int(parts[0]), int(parts[-1])
    except ValueError:
        raise UsageError(f"{flag} must be {forms}, not {text!r}") from None
    if not (lo <= width <= hi and lo <= height <= hi):
        raise UsageError(f"{flag} {text} is outside {lo}..{hi} a side, {what}")
    return width, height


def _frame_size(text):
    """``--size``, when given: ``N`` for N x N or ``WxH``, a frame the host
    can render; as :func:`~hshade.model.scene.get_scene` takes it."""
    if text is None:
        return None
    width, height = _sides("--size", text, MIN_SIZE, MAX_FRAME, "the frames the host can render")
    return width if width == height else (width, height)


def _check_size(text):
    """``--size``, checked before any work."""
    _frame_size(text)


def _tile(text, engine):
    """``--tile``: ``TWxTH`` (or ``N``) for the module's buffers, or ``none``
    for the whole frame in one viewport, the model engine's reference."""
    if text.strip().lower() == "none":
        if engine != "model":
            raise UsageError(f"--tile none (the whole frame in one viewport) goes with "
                             f"--engine model, not {engine}")
        return None
    return _sides("--tile", text, 1, MAX_TILE, "the tiles the module's buffers hold",
                  forms="TWxTH, N or none (e.g. 32x48)")


def _check_int(flag, value, lo, hi):
    if not lo <= value <= hi:
        raise UsageError(f"{flag} must be from {lo} to {hi}, not {value}")


def _check_mhz(flag, value):
    """A clock in MHz: finite and positive (``float()`` reads "nan", "inf"
    and "1e309" too)."""
    if not (math.isfinite(value) and 0 < value <= MAX_MHZ):
        raise UsageError(f"{flag} must be more than 0 and at most {MAX_MHZ:g} MHz, "
                         f"not {value:g}")


def _check_output(flag, path):
    """An output file: refused at once if it could never be written (its
    folder missing, or the path a folder), not after the work that makes
    it. A failure that only writing finds (a full disk) is caught there."""
    if path is None:
        return
    if not path:
        raise UsageError(f"{flag} needs a file name, not ''")
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path) or path.endswith(os.sep):
        raise UsageError(f"cannot write {path} ({flag}): it is a folder")
    if not os.path.isdir(folder):
        raise UsageError(f"cannot write {path} ({flag}): no folder {folder}")
    if not os.access(folder, os.W_OK):
        raise UsageError(f"cannot write {path} ({flag}): folder {folder} is not writable")


def _subpixel_bits(items):
    """``--param subpixel_bits=N`` of a command that measures the host's
    rounding: N, or None when it is not given. It is the only parameter
    these commands take."""
    from .flow.units import parse_params
    params = parse_params(items)
    other = sorted(set(params) - {"subpixel_bits"})
    if other:
        raise UsageError(f"--param {other[0]}: this command takes --param subpixel_bits=N only")
    return _subpixel_value(params)


def _frame_params(items):
    """``--param`` of a command that draws a frame on the module
    (``render``, ``report``): ``(subpixel_bits, build)``, the positions'
    fractional bits (None when not given) and the build's parameters
    (:data:`~hshade.sim.render.BUILD_PARAMS`: what the module does per
    cycle, not what the host sends). Other module parameters (its tile)
    have flags of their own."""
    from .render import BUILD_PARAMS, build_params
    from .flow.units import parse_params
    params = parse_params(items)
    other = sorted(set(params) - {"subpixel_bits", *BUILD_PARAMS})
    if other:
        raise UsageError(f"--param {other[0]}: this command takes --param subpixel_bits, "
                         f"{', '.join(BUILD_PARAMS)} (the tile: --tile)")
    build = {key: params[key] for key in BUILD_PARAMS if key in params}
    try:
        build_params(build)
    except ValueError as exc:
        raise UsageError(f"--param {exc}") from None
    return _subpixel_value(params), build


def _subpixel_value(params):
    """``params``' subpixel_bits, checked, or None."""
    from ..formats import MAX_SUBPIXEL_BITS
    if "subpixel_bits" not in params:
        return None
    value = params["subpixel_bits"]
    if isinstance(value, bool) or not isinstance(value, int) or not (
            0 <= value <= MAX_SUBPIXEL_BITS):
        raise UsageError(f"--param subpixel_bits must be an integer from 0 to "
                         f"{MAX_SUBPIXEL_BITS}, not {value!r}")
    return value


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(message)


def _module_name(path, unit):
    """The output file's stem, so that the module and its file agree (as
    Verilator's DECLFILENAME asks), when the stem is a Verilog identifier."""
    stem = os.path.splitext(os.path.basename(path))[0]
    return stem if _is_identifier(stem) else f"hshade_{unit}"


def _cmd_generate(args):
    from .flow.units import parse_params
    if args.output is None and args.header is None:
        raise UsageError("generate writes -o FILE (Verilog), --header FILE (C header) or both")
    if args.name is not None and not _is_identifier(args.name):
        raise UsageError(f"--name {args.name!r} is not a Verilog identifier (letters, digits, "
                         f"_ and $, not starting with a digit or $, not a keyword)")
    if args.bus == "axi-stream" and args.unit != "shader":
        raise UsageError(f"--bus axi-stream puts the whole module (--unit shader) behind "
                         f"AXI4-Stream ports, not --unit {args.unit}")
    if args.header is not None and args.unit != "shader":
        raise UsageError(f"--header writes the whole module's (--unit shader) command and "
                         f"output words, not --unit {args.unit}'s")
    for flag, path in (("-o", args.output), ("--header", args.header)):
        if path is not None:
            _check_output(flag, path)
    params = parse_params(args.param)
    other = sorted(set(params) - set(HEADER_PARAMS))
    if args.output is None and other:
        raise UsageError(f"--header alone takes --param width, height and subpixel_bits only, "
                         f"not {other[0]}")
    if args.output is not None:
        _generate_verilog(args, params)
    if args.header is not None:
        _generate_header(args, params)


def _generate_verilog(args, params):
    from .flow.units import build_unit, construct
    from .flow.verilog import to_verilog
    if args.bus == "axi-stream":
        from ..hdl.axis import AxiStreamShader
        unit = construct(AxiStreamShader, params, what="shader --bus axi-stream")
    else:
        unit = build_unit(args.unit, params)
    text = to_verilog(unit, name=args.name or _module_name(args.output, args.unit))
    _write_text("-o", args.output, text)
    latency = getattr(unit, "latency", None)
    bus = ", AXI4-Stream ports" if args.bus == "axi-stream" else ""
    print(f"wrote {args.output} ({args.unit}{bus}" + (f", latency {latency} cycles)"
                                                        if latency is not None else ")"))


#: The module parameters the C header depends on.
HEADER_PARAMS = ("width", "height", "subpixel_bits")


def _generate_header(args, params):
    from .host.header import c_header
    from .flow.units import construct
    # the fragment and frame fields depend on the viewport, the command
    # words on the positions' subpixel bits
    kept = {k: params[k] for k in HEADER_PARAMS if k in params}
    _write_text("--header", args.header, construct(c_header, kept, what="header"))
    print(f"wrote {args.header} (C header of the command words)")


def _write_text(flag, path, text):
    try:
        with open(path, "w") as f:
            f.write(text)
    except OSError as exc:
        raise UsageError(f"cannot write {path} ({flag}): {exc.strerror}") from None


def _format_accuracy(figures):
    def raster_table():
        """The table of ``hshade accuracy --raster``."""
        lo, hi = figures["reciprocal_error"]
        lines = ["rasterizer: interpolation error before rounding, in LSBs of the integer output, "
                 "the largest over the stated set (docs/raster.md); bound: for any triangle",
                 f"{'viewport':10} {'triangles':>9}  {'kind':6} {'max err':>8} {'bound':>7}  "
                 f"{'worst triangle':16} {'pixel':12} {'rounded':>7}"]
        for vp in figures["viewports"]:
            for row, (kind, fig) in enumerate(vp["kinds"].items()):
                size = "x".join(map(str, vp["viewport"])) if row == 0 else ""
                count = vp["triangles"] if row == 0 else ""
                worst = fig["worst"] or {"label": "-", "pixel": "-"}
                pixel = "-" if worst["pixel"] == "-" else "({}, {})".format(*worst["pixel"])
                lines.append(f"{size:10} {count:>9}  {kind:6} {fig['max_err_lsb']:8.3f} "
                             f"{vp['bound_lsb'][kind]:7.3f}  {worst['label']:16} {pixel:12} "
                             f"{fig['max_out_err_lsb']:7.3f}")
        mismatches = sum(vp["coverage_mismatches"] for vp in figures["viewports"])
        lines += [f"rounded: after rounding and clamping, sampled (at most the error + 0.5); "
                  f"count {figures['count']}, seed {figures['seed']}",
                  f"reciprocal's relative error over every area: {lo:.3e} .. {hi:.3e}; "
                  f"coverage: {mismatches} pixels differ from exact edge functions"]
        return "\n".join(lines)

    if "viewports" in figures:
        return raster_table()
    rows = [("unit", "max abs err", "max rel err", "log2(rel)", "samples")]
    def add(name, fig):
        import math
        rows.append((name, f"{fig['max_abs_err']:.3e}", f"{fig['max_rel_err']:.3e}",
                     f"{math.log2(fig['max_rel_err']):.2f}", f"{fig['samples']:,}"))
    for name in ("log2", "exp2", "divider", "power"):
        add(name, figures[name])
    for name, fig in figures["mitchell"].items():
        add(f"mitchell {name}", fig)
    add("light (LSB)", figures["light"])
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    table = "\n".join("  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                                for i, (c, w) in enumerate(zip(r, widths))) for r in rows)

    def light_float_table(figures):
        """``light_float`` as text: the largest error per range of n, the worst
        n, and the exponents above 1 LSB."""
        ranges = ((1, 32), (33, 64), (65, 128), (129, 192), (193, 255))
        lines = ["light unit end to end from the float lighting (L, H rounded to unit length), "
                 "against float64 Eq. 1, largest error in 8-bit LSB by n:",
                 f"{'build':10} " + " ".join(f"{f'n {lo}-{hi}':>10}" for lo, hi in ranges)
                 + f" {'worst n':>8}  above 1 LSB"]
        for name, fig in figures.items():
            by_n = dict(zip(fig["exponents"], fig["max_abs_err_by_n"]))
            cells = [max(v for n, v in by_n.items() if lo <= n <= hi) for lo, hi in ranges]
            above = [n for n, v in by_n.items() if v > 1]
            lines.append(f"{name:10} " + " ".join(f"{c:10.3f}" for c in cells)
                         + f" {fig['worst_n']:>8}  "
                         + (f"{len(above)} n, from n = {above[0]}" if above else "none"))
        return "\n".join(lines)

    return table + "\n" + light_float_table(figures["light_float"])


def _cmd_accuracy(args):
    if args.raster:
        from ..formats import RasterConfig
        from ..model.raster import ACCURACY_COUNT, raster_error_figures
        from .flow.units import construct, parse_params
        count = ACCURACY_COUNT if args.count is None else args.count
        _check_int("--count", count, 0, MAX_ACCURACY_COUNT)
        params = parse_params(args.param)
        construct(RasterConfig, params, what="raster")     # a bad --param, before the work
        figures = raster_error_figures(count=count, **params)
        print(json.dumps(figures, indent=2) if args.json else _format_accuracy(figures))
        return
    if args.count is not None or args.param:
        raise UsageError("--count and --param go with --raster")
    from ..model.accuracy import arithmetic_accuracy
    figures = arithmetic_accuracy()
    if args.json:
        print(json.dumps(figures, indent=2))
    else:
        print(_format_accuracy(figures))
        print(f"power: absolute error in units of full scale (1.0), worst at "
              f"n = {figures['power']['worst_n']}; {figures['power']['max_abs_err'] * 512:.2f}/512")


def _cmd_schedule(args):
    from .flow.schedule import format_schedule, schedule
    from .flow.units import parse_params
    sched = schedule(args.unit, parse_params(args.param))
    print(json.dumps(sched, indent=2) if args.json else format_schedule(sched))


def _check_synth(args):
    from .flow.synth import DEVICES
    _check_mhz("--freq", args.freq)
    _check_int("--seed", args.seed, 0, MAX_SEED)
    _check_int("--lut-mul-width", args.lut_mul_width, 0, 64)
    if not (math.isfinite(args.timeout) and args.timeout >= 0):
        raise UsageError(f"--timeout must be 0 or more minutes, not {args.timeout:g} "
                         f"(0: no limit)")
    has_dsp = DEVICES[args.device].has_dsp
    if args.dsp_registers is not None and not has_dsp:
        raise UsageError(f"--dsp-registers places registers in ECP5's MULT18X18D; "
                         f"{args.device} has no such block (Yosys infers its DSPs)")
    if args.keep is not None and (not args.keep or os.path.exists(args.keep)
                                  and not os.path.isdir(args.keep)):
        raise UsageError(f"--keep {args.keep!r} must name a folder, not a file")


def _cmd_synth(args):
    from .flow.synth import check_tools, synthesize, SynthError
    from .flow.units import build_unit, parse_params
    _check_synth(args)
    try:
        # before the unit is built: one built and not elaborated warns
        check_tools(args.device)
        params = parse_params(args.param)
        unit = build_unit(args.unit, params)
        figures = synthesize(unit, device=args.device, freq_mhz=args.freq, seed=args.seed,
                             lut_mul_width=args.lut_mul_width,
                             dsp_registers=args.dsp_registers or "input", keep=args.keep,
                             timeout_min=args.timeout or None, name=args.unit)
    except SynthError as exc:
        raise UsageError(str(exc).splitlines()[0]) from None
    figures.update(unit=args.unit, params=params, seed=args.seed)
    if args.json:
        print(json.dumps(figures, indent=2))
    else:
        print(f"{args.unit} on {figures['device']}: Fmax {figures['fmax_mhz']:.1f} MHz, "
              f"{figures['lut4']} LUT4, {figures['ff']} FF, "
              f"{figures['dsp']} of {figures['dsp_available']} DSP, "
              f"{figures['bram']} BRAM; {figures['lut_multipliers']} multipliers in logic "
              f"(registered I/O, seed {args.seed})")


def _save(path, write):
    try:
        write(path)
    except OSError as exc:
        reason = exc.strerror or str(exc) or type(exc).__name__
        raise UsageError(f"cannot write {path}: {reason}") from None


def _check_render(args):
    _check_size(args.size)
    _tile(args.tile, args.engine)
    _check_int("--scale", args.scale, 1, MAX_SCALE)
    if args.vcd is not None and args.engine != "rtl":
        raise UsageError(f"--vcd needs --engine rtl (the Amaranth simulator writes it), "
                         f"not {args.engine}")
    _check_output("--vcd", args.vcd)
    _check_output("-o", args.output)
    return _frame_params(args.param)


def _cmd_render(args):
    from .host.images import save_png
    from .render import run_frame
    bits, build = _check_render(args)
    frame = run_frame(args.scene, args.mode, args.engine, size=_frame_size(args.size),
                      tile=_tile(args.tile, args.engine), vcd=args.vcd, progress=True,
                      subpixel_bits=bits, build=build)
    _save(args.output, lambda p: save_png(frame.rgb, p, scale=args.scale))
    height, width = frame.rgb.shape[:2]
    count = 0 if frame.tiles is None else len(frame.tiles)
    tiles = "one viewport" if not count else f"{count} tile" + ("s" if count > 1 else "")
    print(f"wrote {args.output}: {args.scene}, {args.mode}, {args.engine}; "
          f"{len(frame.fragments)} fragments, {frame.phong_polygons} of {frame.polygons_sent} "
          f"polygons Phong; {width}x{height} in {tiles}")


def _cmd_figure(args):
    from .host.images import figure
    from .render import run_frame
    _check_size(args.size)
    _check_output("-o", args.output)
    panels = []
    for letter, mode in zip("abcd", ("flat", "gouraud", "phong", "htest")):
        frame = run_frame(args.scene, mode, args.engine, size=_frame_size(args.size),
                          progress=True)
        label = f"({letter}) {'H-test' if mode == 'htest' else mode.capitalize()}"
        if mode == "htest":
            label += f": {frame.phong_polygons}/{frame.polygons_sent} Phong"
        panels.append((label, frame.rgb))
    title = f"Figure 1: {args.scene}, {args.engine} engine"
    _save(args.output, lambda p: figure(panels, p, title=title))
    print(f"wrote {args.output}")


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


def _cmd_report(args):
    from .render import report
    size = _frame_size(args.size)
    tile = _tile(args.tile, args.engine)
    _check_mhz("--clock", args.clock)
    bits, build = _frame_params(args.param)
    rep = report(args.scene, args.mode, args.engine, size=size, tile=tile,
                 clock_mhz=args.clock, progress=not args.json, subpixel_bits=bits, build=build)
    if args.json:
        print(json.dumps(rep, indent=2, allow_nan=False))
    else:
        print(_format_report(rep))


def _cmd_builds(args):
    from .studies import builds as b
    devices = args.device or ["ecp5-25k", "ecp5-85k"]
    if args.synth_dir is not None and not os.path.isdir(args.synth_dir):
        raise UsageError(f"--synth-dir {args.synth_dir!r}: no such folder")
    if args.synth_dir is None and args.device:
        raise UsageError("--device goes with --synth-dir (the area figures)")
    if args.synth_dir is not None and not args.no_synth:
        from .flow.synth import SynthError, check_tools
        try:
            for device in devices:
                check_tools(device)
        except SynthError as exc:
            raise UsageError(str(exc)) from None
    cycles = {build: b.build_cycles(build, engine=args.engine) for build in b.BUILDS}
    scenes, modes, size = b.DIFFERENCE_FRAMES
    out = {"cycles": cycles, "shared_light_difference": b.shared_light_difference(scenes, modes,
                                                                                 size)}
    if args.synth_dir is not None:
        log = (lambda text: None) if args.json else (lambda text: print(text, file=sys.stderr))
        synth = {(build, device): b.synth_results(args.synth_dir, build, device,
                                                  run_missing=not args.no_synth, progress=log)
                 for build in b.BUILDS for device in devices}
        out["rows"] = b.efficiency_rows(cycles, synth)
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(b.format_cycles(cycles))
    print()
    print(b.format_difference(out["shared_light_difference"], size))
    if "rows" in out:
        print()
        print(b.format_rows(out["rows"]))


def _cmd_tiles(args):
    from .studies.tilecost import format_cost, tile_cost
    size = _frame_size(args.size)
    tiles = [_tile(text, args.engine) for text in (args.tile or ["32x32", "64x64", "128x128"])]
    get_scene(args.scene, size)          # a bad --scene or scene file, before the work
    cost = tile_cost(args.scene, args.mode, size, tiles, engine=args.engine)
    print(json.dumps(cost, indent=2) if args.json else format_cost(cost))


def _cmd_bench(args):
    _check_size(args.size)
    _check_int("--runs", args.runs, 1, MAX_RUNS)
    if args.what == "model":
        return _bench_model(args)
    if args.no_verilator:
        raise UsageError("--no-verilator goes with bench model (bench sim measures the "
                         "Verilator engine)")
    from .studies.bench import bench_sim
    size = _frame_size(args.size)
    fig = bench_sim(args.scene, args.mode, 64 if size is None else size, runs=args.runs)
    if args.json:
        print(json.dumps(fig, indent=2))
        return
    print(f"{fig['scene']} {_shown_size(fig['size'])} {fig['mode']}: {fig['cycles']} cycles, "
          f"{fig['fragments']} fragments")
    print(f"Amaranth simulator  {fig['pysim_cycles_per_s']:12,.0f} cycles/s")
    print(f"Verilator engine    {fig['verilator_cycles_per_s']:12,.0f} cycles/s "
          f"({fig['speedup']:.0f}x)")
    print(f"NumPy model         {fig['model_pixels_per_s']:12,.0f} pixels/s")


def _bench_model(args):
    from .studies.bench import bench_model
    size = _frame_size(args.size)
    get_scene(args.scene, size)               # a bad --scene or scene file, before the work
    fig = bench_model(args.scene, args.mode, size, runs=args.runs,
                      verilator=not args.no_verilator)
    if args.json:
        print(json.dumps(fig, indent=2))
        return
    print(f"{fig['scene']} {_shown_size(fig['size'])} {fig['mode']}: {fig['triangles']:,} "
          f"triangles, {fig['pixels']:,} pixels")
    print(f"NumPy model       {fig['pixels_per_s']:12,.0f} pixels/s "
          f"{fig['triangles_per_s']:10,.0f} triangles/s  ({fig['seconds'] * 1e3:.1f} ms)")
    if "verilator_pixels_per_s" in fig:
        print(f"Verilator engine  {fig['verilator_pixels_per_s']:12,.0f} pixels/s "
              f"{fig['verilator_triangles_per_s']:10,.0f} triangles/s  "
              f"(model {fig['model_over_verilator']:.1f}x)")


def _shown_size(size):
    """A figure's ``size`` (N, or [width, height]) as ``WxH``."""
    width, height = size if isinstance(size, (list, tuple)) else (size, size)
    return f"{width}x{height}"


def _square_size(text, command):
    """``--size N`` of a command that compares with the ideal renderer,
    which draws square frames."""
    size = _frame_size(text)
    if not isinstance(size, int):
        raise UsageError(f"--size {text}: {command} compares square frames, give --size N")
    return size


def _cmd_quality(args):
    from ..model.quality import quality_report, plot_sweeps
    size = _square_size(args.size, "quality")
    bits = _subpixel_bits(args.param) or 0
    _check_output("--plot", args.plot)
    rep = quality_report(size=size, geometry=args.geometry, subpixel_bits=bits)
    if args.plot:
        _save(args.plot, lambda p: plot_sweeps(rep["sweeps"], p, rep["adaptive_sweeps"],
                                                        rep["scenes"]))
    if args.json:
        print(json.dumps(rep, indent=2, allow_nan=False, default=str))
        return
    _print_quality(rep, bits)
    if args.plot:
        print(f"wrote {args.plot}")


def _vs_phong(figures):
    """A tested mode's Phong fraction and PSNR against all-Phong, as text."""
    db = figures["psnr_vs_phong_db"]
    return (f"{figures['threshold']:5.3f} {figures['phong_fraction']:6.1%} "
            + (f"{db:6.2f}dB" if db else "  equal "))


def _print_quality(rep, bits):
    """``hshade quality``'s tables."""
    from fractions import Fraction
    from ..formats import DIFFUSE_LIMIT_BOUND
    print(f"fixed-point model ({bits} subpixel bits) against the float64 ideal of the "
          f"{rep['geometry']} geometry, {rep['size']}x{rep['size']} "
          f"(PSNR dB / max error in 8-bit LSBs); H-test and adaptive test (E = "
          f"{Fraction(rep['diffuse_limit_lsb']).limit_denominator(3)} LSB): Phong polygons, "
          f"PSNR against all-Phong")
    print(f"{'scene':10} {'n':>4}  {'flat':>12} {'gouraud':>12} {'phong':>12} {'htest':>12}"
          f"  {'H-test: T, Phong, dB':>21} {'adaptive: T, Phong, dB':>23} "
          f"{'Phong, no norm':>15}")
    for name, by_n in rep["scenes"].items():
        for n, modes in by_n.items():
            cells = "".join(f" {m['psnr_db']:6.2f}/{m['max_err_lsb']:4.2f}"
                            for m in (modes[k] for k in ("flat", "gouraud", "phong", "htest")))
            off = rep["normalize_off"][name][n]["phong"]
            mark = "*" if name in rep["untuned"] else ""
            print(f"{name + mark:10} {n:>4} {cells}  "
                  f"{_vs_phong(modes['htest']):>21} {_vs_phong(modes['adaptive']):>23} "
                  f"{off['psnr_db']:8.2f}/{off['max_err_lsb']:4.2f}")
    if rep["untuned"]:
        print("* a mesh no rule was tuned on")
    print(f"adaptive test at the bound from the quality target alone, E = "
          f"{DIFFUSE_LIMIT_BOUND} LSB: T, Phong, dB against all-Phong")
    for name, by_n in rep["adaptive_bound"].items():
        print(f"{name:10} " + "  ".join(f"n = {n}: {_vs_phong(fig)}" for n, fig in by_n.items()))
    print("edge pixels whose coverage differs from the ideal's (owning triangle, or covered)")
    for name, cov in rep["coverage"].items():
        print(f"{name:8} {cov['edge_pixel_diff']:7.2%} of {cov['edge_pixels']} edge pixels, "
              f"{cov['silhouette_pixel_diff']:7.2%} of {cov['silhouette_pixels']} on the "
              f"outline")


#: The most frames and the largest step (degrees) of ``hshade rotation``.
MAX_ROTATION_FRAMES = 360
MAX_ROTATION_STEP = 45.0
#: The frames, the side of the window on the outline and the zoom of the
#: strip image.
STRIP_FRAMES = 5
STRIP_SIDE = 24
STRIP_SCALE = 8


def _rotation_bits(items):
    """The subpixel bits ``hshade rotation`` measures: whole pixels and
    ``--param subpixel_bits=N``, or the default set."""
    from ..model.rotation import ROTATION_BITS
    bits = _subpixel_bits(items)
    return ROTATION_BITS if bits is None else tuple(sorted({0, bits}))


def _cmd_rotation(args):
    from ..model.rotation import rotation_report, rotation_runs
    size = _square_size(args.size, "rotation")
    _check_int("--frames", args.frames, 2, MAX_ROTATION_FRAMES)
    if not (math.isfinite(args.step) and 0 < args.step <= MAX_ROTATION_STEP):
        raise UsageError(f"--step must be more than 0 and at most {MAX_ROTATION_STEP:g} "
                         f"degrees, not {args.step:g}")
    bits = _rotation_bits(args.param)
    _check_output("--strip", args.strip)
    scene = get_scene(args.scene, size)
    runs = rotation_runs(scene, bits, frames=args.frames, step=args.step, mode=args.mode)
    rep = rotation_report(scene, size=size, frames=args.frames, step=args.step,
                          mode=args.mode, runs=runs)
    if args.strip:
        _save(args.strip, lambda p: _rotation_strip(runs, args.step, p))
    if args.json:
        print(json.dumps(rep, indent=2, allow_nan=False))
        return
    print(f"{rep['scene']} {size}x{size}, {rep['mode']}: {rep['frames']} frames "
          f"{rep['step_deg']:g} degrees apart, turned about the view axis")
    print(f"{'bits':>5} {'max count step':>15} {'max step err':>13} {'max count err':>14} "
          f"{'min PSNR dB':>12} {'unchanged':>10}")
    for key, row in rep["runs"].items():
        psnr = "-" if row["min_psnr_db"] is None else f"{row['min_psnr_db']:.2f}"
        print(f"{key:>5} {row['max_count_step']:15} {row.get('max_step_err', '-'):>13} "
              f"{row.get('max_count_err', '-'):>14} {psnr:>12} {row['unchanged_pairs']:10}")
    if args.strip:
        print(f"wrote {args.strip}")


def _rotation_strip(runs, step, path):
    """Zoomed windows on the outline, a few frames apart, one row per
    subpixel bits: whole pixels, and 4 bits (or the other bits measured)."""
    from ..model.rotation import edge_crop
    from .host.images import grid
    model = [run for run in runs if run.subpixel_bits is not None]
    fine = [run for run in model if run.subpixel_bits == 4] or model[1:2]
    shown = model[:1] + fine[:1]
    frames = len(shown[0].images)
    picks = np.unique(np.linspace(0, frames - 1, min(STRIP_FRAMES, frames)).round().astype(int))
    y0, x0 = edge_crop(shown[0].covered[0], STRIP_SIDE)
    window = (slice(y0, y0 + STRIP_SIDE), slice(x0, x0 + STRIP_SIDE))
    rows = [(f"{run.subpixel_bits} subpixel bits",
             [(f"frame {k}: {k * step:g} deg", run.images[k][window]) for k in picks])
            for run in shown]
    grid(rows, path, scale=STRIP_SCALE,
         title=f"the outline at ({x0}, {y0}), {STRIP_SIDE}x{STRIP_SIDE} pixels")


def _scene_args(p, engines):
    p.add_argument("--scene", required=True,
                   help="square10, fill, sphere, torus, cube, or a .json/.toml scene file")
    p.add_argument("--size", metavar="WxH",
                   help=f"the frame, W x H pixels, or N for N x N ({MIN_SIZE} to {MAX_FRAME} a "
                        f"side; default: the scene file's, or 64)")
    p.add_argument("--engine", default=engines[0], choices=engines)
    p.add_argument("--tile", default=f"{DEFAULT_TILE[0]}x{DEFAULT_TILE[1]}", metavar="TWxTH",
                   help=f"draw the frame in tiles of the module's buffers, TW x TH (1 to "
                        f"{MAX_TILE} a side; default {DEFAULT_TILE[0]}x{DEFAULT_TILE[1]}, the "
                        f"module's), or none: the whole frame in one viewport (--engine model)")


def _subpixel_arg(p):
    p.add_argument("--param", action="append", metavar="subpixel_bits=N",
                   help="the module's fractional bits of vertex positions, 0 (whole pixels, "
                        "the default) to 8")


def _frame_param_arg(p):
    p.add_argument("--param", action="append", metavar="KEY=VALUE",
                   help="the module's subpixel_bits (0, whole pixels, the default, to 8), "
                        "pixel_interval (cycles per pixel: 2, the default, or 1) and "
                        "light_units (2, the default, or 1: one time-shared)")


def build_parser():
    parser = _Parser(prog="hshade", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    gen = sub.add_parser("generate", help="write the Verilog of a unit")
    from .flow.units import UNITS, DEFAULT_UNIT
    gen.add_argument("--unit", default=DEFAULT_UNIT, choices=list(UNITS), metavar="NAME",
                     help=f"one of: {', '.join(UNITS)} (default {DEFAULT_UNIT}, the whole module)")
    gen.add_argument("-o", "--output", metavar="FILE", help="the Verilog")
    gen.add_argument("--bus", choices=["native", "axi-stream"], default="native",
                     help="the whole module's ports: its streams (native, the default) or "
                          "AXI4-Stream (axi-stream, docs/axis.md)")
    gen.add_argument("--header", metavar="FILE",
                     help="write the C header of the command words and the fragment and "
                          "frame fields (docs/axis.md)")
    gen.add_argument("--param", action="append", metavar="KEY=VALUE",
                     help="a constructor parameter of the unit (repeatable)")
    gen.add_argument("--name", help="Verilog module name (default: the output file's stem)")
    gen.set_defaults(func=_cmd_generate)

    from .flow.synth import DEVICES, DSP_REGISTERS, LUT_MUL_WIDTH
    syn = sub.add_parser("synth", help="synthesize, place and route: Fmax and resources")
    syn.add_argument("--unit", default=DEFAULT_UNIT, choices=list(UNITS), metavar="NAME")
    syn.add_argument("--device", default="ecp5-25k", choices=list(DEVICES))
    syn.add_argument("--param", action="append", metavar="KEY=VALUE")
    syn.add_argument("--freq", type=float, default=100.0,
                     help=f"target MHz (default 100, at most {MAX_MHZ:g})")
    syn.add_argument("--seed", type=int, default=1, help="placer seed (default 1)")
    syn.add_argument("--lut-mul-width", type=int, default=LUT_MUL_WIDTH, metavar="BITS",
                     help="build a multiplier from logic, not a DSP block, when an operand "
                          f"is narrower than BITS (default {LUT_MUL_WIDTH}; 0: all in DSP)")
    syn.add_argument("--dsp-registers", choices=DSP_REGISTERS,
                     help="which registers of a light unit's multiplication go into its "
                          "MULT18X18D on ECP5: all, input (default), output, or none")
    syn.add_argument("--timeout", type=float, default=60.0, metavar="MINUTES",
                     help="stop a tool (yosys, nextpnr) that runs longer than this "
                          "(default 60; 0: no limit)")
    syn.add_argument("--keep", metavar="DIR",
                     help="keep the build (Verilog, netlist, yosys.log, nextpnr.log) in DIR")
    syn.add_argument("--json", action="store_true", help="print JSON")
    syn.set_defaults(func=_cmd_synth)

    from ..formats import MODE_NAMES
    modes = list(MODE_NAMES.values())
    ren = sub.add_parser("render", help="render a scene to PNG")
    _scene_args(ren, ["model", "rtl", "verilator"])
    ren.add_argument("--mode", required=True, choices=modes)
    ren.add_argument("-o", "--output", required=True, metavar="FILE")
    ren.add_argument("--vcd", metavar="FILE", help="waveform of the RTL run (engine rtl)")
    ren.add_argument("--scale", type=int, default=1,
                     help=f"pixels per frame pixel in the PNG (1 to {MAX_SCALE})")
    _frame_param_arg(ren)
    ren.set_defaults(func=_cmd_render)

    fig = sub.add_parser("figure", help="the paper's Figure 1: flat, Gouraud, Phong, H-test")
    fig.add_argument("--scene", default="sphere")
    fig.add_argument("--size", metavar="WxH", help="the frame, W x H pixels, or N for N x N")
    fig.add_argument("--engine", default="model", choices=["model", "rtl", "verilator"])
    fig.add_argument("-o", "--output", required=True, metavar="FILE")
    fig.set_defaults(func=_cmd_figure)

    rep = sub.add_parser("report", help="cycles per polygon, from a cycle-accurate run")
    _scene_args(rep, ["rtl", "verilator"])
    rep.add_argument("--mode", required=True, choices=modes)
    rep.add_argument("--clock", type=float, default=68.9, metavar="MHZ",
                     help=f"clock for the rates (default 68.9, the paper's; at most "
                          f"{MAX_MHZ:g})")
    rep.add_argument("--json", action="store_true")
    _frame_param_arg(rep)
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

    bld = sub.add_parser("builds", help="the rate and area builds side by side: cycles, "
                                        "resources, Mpixel/s per 1,000 LUT4 and per DSP")
    bld.add_argument("--engine", default="verilator", choices=["verilator", "rtl"])
    bld.add_argument("--synth-dir", metavar="DIR",
                     help="the folder of the builds' synth --json results (read, and any "
                          "missing one synthesized into it: tens of minutes each)")
    from .flow.synth import DEVICES
    bld.add_argument("--device", action="append", choices=list(DEVICES),
                     help="with --synth-dir: a device (repeat it; default ecp5-25k, ecp5-85k)")
    bld.add_argument("--no-synth", action="store_true",
                     help="with --synth-dir: use the results there, synthesize none")
    bld.add_argument("--json", action="store_true")
    bld.set_defaults(func=_cmd_builds)

    ben = sub.add_parser("bench", help="speed of the engines (sim) or of the model (model)")
    ben.add_argument("what", choices=["sim", "model"],
                     help="sim: each engine's simulated cycles per second; model: the model's "
                          "pixels and triangles per second beside the Verilator engine's")
    ben.add_argument("--scene", default="sphere",
                     help="square10, fill, sphere, torus, cube, or a .json/.toml scene file")
    ben.add_argument("--mode", default="phong", choices=modes)
    ben.add_argument("--size", metavar="WxH",
                     help="the frame, W x H pixels in one viewport, or N for N x N (default 64; "
                          "for model, a scene file's own size)")
    ben.add_argument("--runs", type=int, default=3,
                     help=f"runs per engine, the fastest counted (default 3, at most {MAX_RUNS})")
    ben.add_argument("--no-verilator", action="store_true",
                     help="model: the model's figures alone, without building the Verilator "
                          "engine")
    ben.add_argument("--json", action="store_true")
    ben.set_defaults(func=_cmd_bench)

    qua = sub.add_parser("quality", help="image quality against the float64 ideal; H-test sweep")
    qua.add_argument("--size", default="64", metavar="N", help="the frame N x N (default 64)")
    qua.add_argument("--json", action="store_true")
    qua.add_argument("--plot", metavar="FILE", help="write the threshold sweep plot (PNG)")
    qua.add_argument("--geometry", choices=["rounded", "float"], default="rounded",
                     help="the ideal's vertex positions: those the module takes (rounded, the "
                          "default: the shading arithmetic alone) or the float ones they were "
                          "rounded from (float: the rounding of positions counts too)")
    _subpixel_arg(qua)
    qua.set_defaults(func=_cmd_quality)

    from ..model.rotation import ROTATION_FRAMES, ROTATION_SIZE, ROTATION_STEP
    rot = sub.add_parser("rotation", help="a mesh turned in small steps: how smoothly its "
                                          "coverage follows, per subpixel bits")
    rot.add_argument("--scene", default="torus",
                     help="square10, fill, sphere, torus, cube, or a .json/.toml scene file "
                          "(default torus)")
    rot.add_argument("--size", default=str(ROTATION_SIZE), metavar="N",
                     help=f"the frame N x N (default {ROTATION_SIZE})")
    rot.add_argument("--mode", default="phong", choices=modes)
    rot.add_argument("--frames", type=int, default=ROTATION_FRAMES,
                     help=f"frames (default {ROTATION_FRAMES}, 2 to {MAX_ROTATION_FRAMES})")
    rot.add_argument("--step", type=float, default=ROTATION_STEP, metavar="DEGREES",
                     help=f"the turn between frames (default {ROTATION_STEP:g})")
    rot.add_argument("--param", action="append", metavar="subpixel_bits=N",
                     help="measure whole pixels and N subpixel bits (default: 0, 2, 4 and 8)")
    rot.add_argument("--strip", metavar="FILE",
                     help="write zoomed windows on the outline, a few frames apart (PNG)")
    rot.add_argument("--json", action="store_true")
    rot.set_defaults(func=_cmd_rotation)

    acc = sub.add_parser("accuracy", help="measure the arithmetic units against float64")
    acc.add_argument("--json", action="store_true", help="print JSON")
    acc.add_argument("--raster", action="store_true",
                     help="the rasterizer's interpolation error over the stated set of "
                          "triangles (docs/raster.md), per viewport and channel kind")
    acc.add_argument("--count", type=int, metavar="N",
                     help="with --raster: random triangles and steep ones per viewport "
                          "(default 400 each)")
    acc.add_argument("--param", action="append", metavar="KEY=VALUE",
                     help="with --raster: a rasterizer parameter, e.g. table_size=256")
    acc.set_defaults(func=_cmd_accuracy)

    from .flow.schedule import SCHEDULED_UNITS
    sch = sub.add_parser("schedule", help="a unit's pipeline steps and latency, from its build")
    sch.add_argument("--unit", required=True, choices=list(SCHEDULED_UNITS), metavar="NAME",
                     help=f"one of: {', '.join(SCHEDULED_UNITS)}")
    sch.add_argument("--param", action="append", metavar="KEY=VALUE",
                     help="a constructor parameter of the unit (repeatable)")
    sch.add_argument("--json", action="store_true", help="print the schedule as JSON")
    sch.set_defaults(func=_cmd_schedule)
    return parser


def _one_line(exc):
    return " ".join(str(exc).splitlines()) or type(exc).__name__


def main(argv=None):
    from ..model.fast import keep_freed_memory
    keep_freed_memory()          # the model's temporaries reuse pages (model/fast.py)
    try:
        args = build_parser().parse_args(argv)
        # the inputs are checked so that no floating-point fault can happen:
        # one that does is a bug, raised where it happens rather than warned
        # about and carried on as NaN (underflow to zero is harmless)
        with np.errstate(over="raise", divide="raise", invalid="raise"):
            args.func(args)
    except USER_ERRORS as exc:
        print(f"hshade: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader went away (`hshade schedule ... | head`): not an error;
        # stdout is pointed at /dev/null so that closing it at exit is quiet
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
