"""What the commands share: the usage error, the limits, the checks each
command makes before any work, and the flags several commands take."""

import argparse
import math
import os
import re

from ...formats import MAX_SUBPIXEL_BITS
from ...model.scene import MAX_FRAME, MIN_SIZE, SceneError
from ..flow.units import ParameterError, parse_params
from ..render import BUILD_PARAMS, DEFAULT_TILE, build_params


class UsageError(Exception):
    """A problem with what the user asked for: one line, exit code 2."""


#: The errors a user can cause. Only these are reported as one line: a
#: ``ValueError`` or ``TypeError`` from anywhere else is a bug.
USER_ERRORS = (UsageError, SceneError, ParameterError)


class Parser(argparse.ArgumentParser):
    """A parser whose errors are :class:`UsageError`, reported as one line."""

    def error(self, message):
        raise UsageError(message)


#: The highest clock ``--freq`` and ``--clock`` take, in MHz: beyond any
#: FPGA these designs are placed on.
MAX_MHZ = 1000.0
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


def is_identifier(name):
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


def frame_size(text):
    """``--size``, when given: ``N`` for N x N or ``WxH``, a frame the host
    can render; as :func:`~hshade.model.scene.get_scene` takes it."""
    if text is None:
        return None
    width, height = _sides("--size", text, MIN_SIZE, MAX_FRAME, "the frames the host can render")
    return width if width == height else (width, height)


def check_size(text):
    """``--size``, checked before any work."""
    frame_size(text)


def parse_tile(text, engine):
    """``--tile``: ``TWxTH`` (or ``N``) for the module's buffers, or ``none``
    for the whole frame in one viewport, the model engine's reference."""
    if text.strip().lower() == "none":
        if engine != "model":
            raise UsageError(f"--tile none (the whole frame in one viewport) goes with "
                             f"--engine model, not {engine}")
        return None
    return _sides("--tile", text, 1, MAX_TILE, "the tiles the module's buffers hold",
                  forms="TWxTH, N or none (e.g. 32x48)")


def check_int(flag, value, lo, hi):
    if not lo <= value <= hi:
        raise UsageError(f"{flag} must be from {lo} to {hi}, not {value}")


def check_mhz(flag, value):
    """A clock in MHz: finite and positive (``float()`` reads "nan", "inf"
    and "1e309" too)."""
    if not (math.isfinite(value) and 0 < value <= MAX_MHZ):
        raise UsageError(f"{flag} must be more than 0 and at most {MAX_MHZ:g} MHz, "
                         f"not {value:g}")


def check_output(flag, path):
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


def subpixel_param(items):
    """``--param subpixel_bits=N`` of a command that measures the host's
    rounding: N, or None when it is not given. It is the only parameter
    these commands take."""
    params = parse_params(items)
    other = sorted(set(params) - {"subpixel_bits"})
    if other:
        raise UsageError(f"--param {other[0]}: this command takes --param subpixel_bits=N only")
    return _subpixel_value(params)


def frame_params(items):
    """``--param`` of a command that draws a frame on the module
    (``render``, ``report``): ``(subpixel_bits, build)``, the positions'
    fractional bits (None when not given) and the build's parameters
    (:data:`~hshade.sim.render.BUILD_PARAMS`: what the module does per
    cycle, not what the host sends). Other module parameters (its tile)
    have flags of their own."""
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
    if "subpixel_bits" not in params:
        return None
    value = params["subpixel_bits"]
    if isinstance(value, bool) or not isinstance(value, int) or not (
            0 <= value <= MAX_SUBPIXEL_BITS):
        raise UsageError(f"--param subpixel_bits must be an integer from 0 to "
                         f"{MAX_SUBPIXEL_BITS}, not {value!r}")
    return value


def save(path, write):
    """``write(path)``, a failure to write being the user's (a full disk,
    a file in the way) and one line."""
    try:
        write(path)
    except OSError as exc:
        reason = exc.strerror or str(exc) or type(exc).__name__
        raise UsageError(f"cannot write {path}: {reason}") from None


# -- flags several commands take ----------------------------------------------

def add_scene_args(p, engines):
    """``--scene``, ``--size``, ``--engine`` (the first of ``engines`` the
    default) and ``--tile``."""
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


def add_subpixel_param(p):
    """``--param``, read by :func:`subpixel_param`."""
    p.add_argument("--param", action="append", metavar="subpixel_bits=N",
                   help="the module's fractional bits of vertex positions, 0 (whole pixels, "
                        "the default) to 8")


def add_frame_params(p):
    """``--param``, read by :func:`frame_params`."""
    p.add_argument("--param", action="append", metavar="KEY=VALUE",
                   help="the module's subpixel_bits (0, whole pixels, the default, to 8), "
                        "pixel_interval (cycles per pixel: 2, the default, or 1) and "
                        "light_units (2, the default, or 1: one time-shared)")
