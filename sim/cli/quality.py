"""``quality`` (image quality against the float64 ideal, the H-test
sweep) and ``rotation`` (how smoothly a turning mesh's coverage follows)."""

import json
import math
from fractions import Fraction

import numpy as np

from ...formats import DIFFUSE_LIMIT_BOUND, MODE_NAMES
from ...model import quality as model_quality
from ...model import rotation as model_rotation
from ...model.rotation import ROTATION_BITS, ROTATION_FRAMES, ROTATION_SIZE, ROTATION_STEP
from ...model.scene import get_scene
from ..host.images import grid
from .common import (UsageError, add_subpixel_param, check_int, check_output, frame_size, save,
                     subpixel_param)

# The work is called through its module (`model_quality.quality_report`,
# `model_rotation.rotation_runs`, ...): the tests replace it there.

#: The most frames and the largest step (degrees) of ``hshade rotation``.
MAX_ROTATION_FRAMES = 360
MAX_ROTATION_STEP = 45.0
#: The frames, the side of the window on the outline and the zoom of the
#: strip image.
STRIP_FRAMES = 5
STRIP_SIDE = 24
STRIP_SCALE = 8


def register(sub):
    """Add ``quality`` and ``rotation`` to ``sub``."""
    qua = sub.add_parser("quality", help="image quality against the float64 ideal; H-test sweep")
    qua.add_argument("--size", default="64", metavar="N", help="the frame N x N (default 64)")
    qua.add_argument("--json", action="store_true")
    qua.add_argument("--plot", metavar="FILE", help="write the threshold sweep plot (PNG)")
    qua.add_argument("--geometry", choices=["rounded", "float"], default="rounded",
                     help="the ideal's vertex positions: those the module takes (rounded, the "
                          "default: the shading arithmetic alone) or the float ones they were "
                          "rounded from (float: the rounding of positions counts too)")
    add_subpixel_param(qua)
    qua.set_defaults(func=_cmd_quality)

    rot = sub.add_parser("rotation", help="a mesh turned in small steps: how smoothly its "
                                          "coverage follows, per subpixel bits")
    rot.add_argument("--scene", default="torus",
                     help="square10, fill, sphere, torus, cube, or a .json/.toml scene file "
                          "(default torus)")
    rot.add_argument("--size", default=str(ROTATION_SIZE), metavar="N",
                     help=f"the frame N x N (default {ROTATION_SIZE})")
    rot.add_argument("--mode", default="phong", choices=list(MODE_NAMES.values()))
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


def _square_size(text, command):
    """``--size N`` of a command that compares with the ideal renderer,
    which draws square frames."""
    size = frame_size(text)
    if not isinstance(size, int):
        raise UsageError(f"--size {text}: {command} compares square frames, give --size N")
    return size


# -- quality --------------------------------------------------------------------

def _cmd_quality(args):
    size = _square_size(args.size, "quality")
    bits = subpixel_param(args.param) or 0
    check_output("--plot", args.plot)
    rep = model_quality.quality_report(size=size, geometry=args.geometry, subpixel_bits=bits)
    if args.plot:
        save(args.plot, lambda p: model_quality.plot_sweeps(rep["sweeps"], p,
                                                            rep["adaptive_sweeps"],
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


# -- rotation -------------------------------------------------------------------

def _rotation_bits(items):
    """The subpixel bits ``hshade rotation`` measures: whole pixels and
    ``--param subpixel_bits=N``, or the default set."""
    bits = subpixel_param(items)
    return ROTATION_BITS if bits is None else tuple(sorted({0, bits}))


def _cmd_rotation(args):
    size = _square_size(args.size, "rotation")
    check_int("--frames", args.frames, 2, MAX_ROTATION_FRAMES)
    if not (math.isfinite(args.step) and 0 < args.step <= MAX_ROTATION_STEP):
        raise UsageError(f"--step must be more than 0 and at most {MAX_ROTATION_STEP:g} "
                         f"degrees, not {args.step:g}")
    bits = _rotation_bits(args.param)
    check_output("--strip", args.strip)
    scene = get_scene(args.scene, size)
    runs = model_rotation.rotation_runs(scene, bits, frames=args.frames, step=args.step,
                                        mode=args.mode)
    rep = model_rotation.rotation_report(scene, size=size, frames=args.frames, step=args.step,
                                         mode=args.mode, runs=runs)
    if args.strip:
        save(args.strip, lambda p: _rotation_strip(runs, args.step, p))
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
    model = [run for run in runs if run.subpixel_bits is not None]
    fine = [run for run in model if run.subpixel_bits == 4] or model[1:2]
    shown = model[:1] + fine[:1]
    frames = len(shown[0].images)
    picks = np.unique(np.linspace(0, frames - 1, min(STRIP_FRAMES, frames)).round().astype(int))
    y0, x0 = model_rotation.edge_crop(shown[0].covered[0], STRIP_SIDE)
    window = (slice(y0, y0 + STRIP_SIDE), slice(x0, x0 + STRIP_SIDE))
    rows = [(f"{run.subpixel_bits} subpixel bits",
             [(f"frame {k}: {k * step:g} deg", run.images[k][window]) for k in picks])
            for run in shown]
    grid(rows, path, scale=STRIP_SCALE,
         title=f"the outline at ({x0}, {y0}), {STRIP_SIDE}x{STRIP_SIDE} pixels")
