"""``builds`` (the rate and area builds side by side) and ``bench`` (the
speed of the engines and of the model)."""

import json
import os
import sys

from ...formats import MODE_NAMES
from ...model.scene import get_scene
from ..flow import synth
from ..flow.synth import DEVICES, SynthError
from ..studies import bench, builds
from .common import UsageError, check_int, check_size, frame_size

# The work is called through its module (`bench.bench_sim`,
# `builds.build_cycles`, `synth.check_tools`): the tests replace it there.

#: The most ``--runs`` of ``bench``: each is a full simulation per engine.
MAX_RUNS = 100


def register(sub):
    """Add ``builds`` and ``bench`` to ``sub``."""
    bld = sub.add_parser("builds", help="the rate and area builds side by side: cycles, "
                                        "resources, Mpixel/s per 1,000 LUT4 and per DSP")
    bld.add_argument("--engine", default="verilator", choices=["verilator", "rtl"])
    bld.add_argument("--synth-dir", metavar="DIR",
                     help="the folder of the builds' synth --json results (read, and any "
                          "missing one synthesized into it: tens of minutes each)")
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
    ben.add_argument("--mode", default="phong", choices=list(MODE_NAMES.values()))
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


# -- builds ---------------------------------------------------------------------

def _check_builds(args, devices):
    if args.synth_dir is not None and not os.path.isdir(args.synth_dir):
        raise UsageError(f"--synth-dir {args.synth_dir!r}: no such folder")
    if args.synth_dir is None and args.device:
        raise UsageError("--device goes with --synth-dir (the area figures)")
    if args.synth_dir is not None and not args.no_synth:
        try:
            for device in devices:
                synth.check_tools(device)
        except SynthError as exc:
            raise UsageError(str(exc)) from None


def _cmd_builds(args):
    devices = args.device or ["ecp5-25k", "ecp5-85k"]
    _check_builds(args, devices)
    cycles = {build: builds.build_cycles(build, engine=args.engine) for build in builds.BUILDS}
    scenes, modes, size = builds.DIFFERENCE_FRAMES
    out = {"cycles": cycles,
           "shared_light_difference": builds.shared_light_difference(scenes, modes, size)}
    if args.synth_dir is not None:
        log = (lambda text: None) if args.json else (lambda text: print(text, file=sys.stderr))
        results = {(build, device): builds.synth_results(args.synth_dir, build, device,
                                                         run_missing=not args.no_synth,
                                                         progress=log)
                   for build in builds.BUILDS for device in devices}
        out["rows"] = builds.efficiency_rows(cycles, results)
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(builds.format_cycles(cycles))
    print()
    print(builds.format_difference(out["shared_light_difference"], size))
    if "rows" in out:
        print()
        print(builds.format_rows(out["rows"]))


# -- bench ----------------------------------------------------------------------

def _cmd_bench(args):
    check_size(args.size)
    check_int("--runs", args.runs, 1, MAX_RUNS)
    if args.what == "model":
        return _bench_model(args)
    if args.no_verilator:
        raise UsageError("--no-verilator goes with bench model (bench sim measures the "
                         "Verilator engine)")
    size = frame_size(args.size)
    fig = bench.bench_sim(args.scene, args.mode, 64 if size is None else size, runs=args.runs)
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
    size = frame_size(args.size)
    get_scene(args.scene, size)               # a bad --scene or scene file, before the work
    fig = bench.bench_model(args.scene, args.mode, size, runs=args.runs,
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
