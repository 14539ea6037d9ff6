"""The module's builds side by side: cycles, area and what each pixel costs
(``hshade builds``).

A build is a choice of :data:`~hshade.sim.render.BUILD_PARAMS`: the
default (two light units, 2 cycles a pixel), ``pixel_interval=1`` (the
pixel light unit's twelve-multiplier form, a cycle a pixel) and
``light_units=1`` (one light unit, time-shared, as in the paper's chip).

Cycles come from :func:`~hshade.sim.render.report` runs of each build
through a cycle-accurate engine. Area and Fmax come from ``hshade synth
--json`` results, one file per build, device and placer seed, named
:func:`synth_file_name` in a folder: ``hshade builds --synth-dir DIR``
reads them and runs the synthesis of any that is missing (a run takes
tens of minutes), so the folder caches the table's slow part. A build
that does not fit a device is recorded as such, with the counts.
"""

import json
import os

import numpy as np

from ..flow.synth import SynthError, synthesize
from ..flow.units import build_unit
from ..render import report, run_frame


__all__ = ["BUILDS", "SEEDS", "REFERENCES", "synth_file_name", "build_cycles", "synth_results",
           "efficiency_rows", "format_rows", "format_cycles", "shared_light_difference",
           "format_difference"]

#: name -> (build parameters, description)
BUILDS = {
    "default": ({}, "2 cycles/pixel, two light units (12 multipliers)"),
    "pixel_interval=1": ({"pixel_interval": 1}, "1 cycle/pixel, two light units (18 multipliers)"),
    "light_units=1": ({"light_units": 1}, "2 cycles/pixel, one light unit (6 multipliers)"),
}

#: The placer seeds every Fmax is measured on.
SEEDS = (1, 2)

#: Designs to compare with, by their published figures: name -> figures.
REFERENCES = {
    "paper's chip (ICCE 1998)": {"fmax_mhz": 68.9, "mpixel_s": 34.5, "dsp": 6,
                                  "note": "ASIC; 6 multipliers, counted as DSP blocks"},
    "RasterIX (typical configuration)": {"mpixel_s": 100.0, "lut": 11000,
                                         "note": "Xilinx 7-series LUT6, no per-pixel lighting"},
}

#: (scene, modes) measured per build: the modes whose cycles differ
#: between builds. square10's cycles per square and steady state come from
#: every mode.
SCENE_MODES = (("square10", ("flat", "gouraud", "phong", "htest")),
               ("fill", ("gouraud", "phong")), ("sphere", ("gouraud", "phong")),
               ("torus", ("gouraud", "phong")))


#: (scenes, modes, size) of :func:`shared_light_difference`: the modes with
#: vertex passes, on the built-in meshes.
DIFFERENCE_FRAMES = (("sphere", "torus", "cube"), ("flat", "gouraud", "htest"), 128)


def shared_light_difference(scenes, modes, size):
    """How far the one-unit build's frames are from the default's: its
    vertex passes are lit by the pixels' unit, which normalizes. Per scene
    and mode (the model's frames, which the RTL equals): the largest
    difference of a channel, in LSB, and the fraction of pixels that
    differ."""
    out = {}
    for scene in scenes:
        for mode in modes:
            two = run_frame(scene, mode, "model", size=size).rgb.astype(np.int64)
            one = run_frame(scene, mode, "model", size=size,
                            build=BUILDS["light_units=1"][0]).rgb.astype(np.int64)
            diff = np.abs(one - two).max(axis=2)
            out[f"{scene}/{mode}"] = {"max_lsb": int(diff.max()),
                                      "pixels_differing": float((diff > 0).mean())}
    return out


def format_difference(diff, size):
    lines = [f"light_units=1 against the default, model frames {size}x{size}: largest "
             f"channel difference (LSB), pixels that differ"]
    lines += [f"  {key:32} {row['max_lsb']}  {row['pixels_differing']:.2%}"
              for key, row in diff.items()]
    return "\n".join(lines)


def synth_file_name(build, device, seed):
    """The file of ``hshade synth --json`` for ``build`` (a :data:`BUILDS`
    name) on ``device`` with placer ``seed``."""
    return f"shader_{build.replace('=', '')}_{device}_s{seed}.json"


def build_cycles(build, *, engine="verilator"):
    """The cycles of ``build`` (a :data:`BUILDS` name) on
    :data:`SCENE_MODES`: per scene and mode, cycles per pixel over the
    whole run and at steady state (the polygons after the first), and
    square10's cycles per square."""
    params = BUILDS[build][0]
    figures = {}
    for scene, modes in SCENE_MODES:
        for mode in modes:
            rep = report(scene, mode, engine, build=params)
            row = {"cycles": rep["total_cycles"], "pixels": rep["pixels"],
                   "cycles_per_pixel": rep["cycles_per_pixel"],
                   "steady_cycles_per_pixel": rep["steady_cycles_per_pixel"]}
            if "cycles_per_square" in rep:
                row["cycles_per_square"] = rep["cycles_per_square"]
            figures[f"{scene}/{mode}"] = row
    figures["steady_worst"] = max(row["steady_cycles_per_pixel"]
                                  for key, row in figures.items()
                                  if key.startswith("square10/"))
    return figures


def synth_results(folder, build, device, *, run_missing=True, progress=print):
    """The ``hshade synth --json`` figures of ``build`` on ``device``, per
    seed of :data:`SEEDS`, from ``folder``; a missing one is synthesized
    and saved first (``run_missing``), else left out. A build that does
    not fit is saved as ``{"error": message}``."""
    results, params = {}, BUILDS[build][0]
    for seed in SEEDS:
        path = os.path.join(folder, synth_file_name(build, device, seed))
        if not os.path.exists(path):
            if not run_missing:
                continue
            progress(f"synthesizing {build} on {device}, seed {seed} (tens of minutes)")
            try:
                figures = synthesize(build_unit("shader", params), device=device, seed=seed)
            except SynthError as exc:
                figures = {"error": str(exc).splitlines()[0]}
            figures.update(unit="shader", params=params, seed=seed)
            with open(path, "w") as f:
                json.dump(figures, f, indent=2)
        results[seed] = _read_result(path, params, device, seed)
    return results


def _read_result(path, params, device, seed):
    """The figures in ``path``, checked to be those of the build, device
    and seed its name says (a ``ValueError`` names the file otherwise)."""
    with open(path) as f:
        figures = json.load(f)
    want = {"unit": "shader", "params": params, "device": device, "seed": seed}
    for key, value in want.items():
        if key in figures and figures[key] != value:
            raise ValueError(f"{path}: {key} is {figures[key]!r}, not {value!r}")
    return figures


def efficiency_rows(cycles, synth):
    """The table's rows: per (build, device) of ``synth`` ({(build,
    device): {seed: figures}}), with ``cycles`` ({build:
    :func:`build_cycles`}): resources, Fmax per seed, cycles per pixel,
    Mpixel/s at the lower Fmax, and that per 1,000 LUT4 and per DSP
    block; then :data:`REFERENCES`."""
    rows = []
    for (build, device), seeds in synth.items():
        row = {"build": build, "device": device,
               "cycles_per_pixel": cycles[build]["steady_worst"],
               "cycles_per_square": {mode: cycles[build][f"square10/{mode}"]["cycles_per_square"]
                                     for mode in ("gouraud", "phong")}}
        errors = [fig["error"] for fig in seeds.values() if "error" in fig]
        if errors or not seeds:
            row["error"] = errors[0] if errors else "not synthesized"
            rows.append(row)
            continue
        first = seeds[min(seeds)]
        row.update({key: first[key] for key in ("lut4", "ff", "dsp", "bram")})
        row["fmax_mhz"] = {seed: fig["fmax_mhz"] for seed, fig in seeds.items()}
        mpix = min(row["fmax_mhz"].values()) / row["cycles_per_pixel"]
        row.update(mpixel_s=mpix, per_klut=mpix / (row["lut4"] / 1000),
                   per_dsp=mpix / row["dsp"] if row["dsp"] else None)
        rows.append(row)
    for name, ref in REFERENCES.items():
        mpix = ref["mpixel_s"]
        rows.append({"reference": name, "fmax_mhz": ref.get("fmax_mhz"), "mpixel_s": mpix,
                     "per_klut": mpix / (ref["lut"] / 1000) if "lut" in ref else None,
                     "per_dsp": mpix / ref["dsp"] if "dsp" in ref else None,
                     "note": ref["note"]})
    return rows


def _number(value, digits=1):
    return "—" if value is None else f"{value:,.{digits}f}"


def _format_row(row):
    """One row of :func:`format_rows`' Markdown table."""
    if "reference" in row:
        return (f"| {row['reference']} | | | | | | {_number(row['fmax_mhz'])} | | "
                f"{_number(row['mpixel_s'])} | {_number(row['per_klut'], 2)} | "
                f"{_number(row['per_dsp'], 2)} | {row['note']} |")
    build = BUILDS[row["build"]][1]
    cpp = f"{row['cycles_per_pixel']:.3f}"
    if "error" in row:
        return f"| {build} | {row['device']} | | | | | | {cpp} | | | | {row['error']} |"
    fmax = " / ".join(f"{row['fmax_mhz'][seed]:.1f}" for seed in sorted(row["fmax_mhz"]))
    return (f"| {build} | {row['device']} | {row['lut4']:,} | {row['ff']:,} | {row['dsp']} | "
            f"{row['bram']} | {fmax} | {cpp} | {row['mpixel_s']:.1f} | {row['per_klut']:.2f} | "
            f"{_number(row['per_dsp'], 2)} | |")


def format_rows(rows):
    """The rows as the Markdown table of the README."""
    head = ("| build | device | LUT4 | FF | DSP | BRAM | Fmax, seeds 1 / 2 (MHz) | "
            "cycles/pixel | Mpixel/s | per 1,000 LUT4 | per DSP | |")
    return "\n".join([head, "|" + "---|" * 12] + [_format_row(row) for row in rows])


def format_cycles(cycles):
    """Per build, the cycles table ``hshade builds`` prints first."""
    keys = [f"{scene}/{mode}" for scene, modes in SCENE_MODES for mode in modes]
    lines = [f"{'scene/mode':18}" + "".join(f"{build:>22}" for build in cycles)]
    for key in keys:
        cells = []
        for figures in cycles.values():
            row = figures[key]
            steady = row["steady_cycles_per_pixel"]
            text = f"{row['cycles_per_pixel']:.3f}" + (f" ({steady:.3f})" if steady else "")
            cells.append(f"{text:>22}")
        lines.append(f"{key:18}" + "".join(cells))
    lines.append(f"{'square10, c/square':18}" + "".join(
        f"{figures['square10/gouraud']['cycles_per_square']:>11.1f} G"
        f"{figures['square10/phong']['cycles_per_square']:>8.1f} P" for figures in cycles.values()))
    lines.append("cycles per pixel over the run (at steady state: the polygons after the first)")
    return "\n".join(lines)
