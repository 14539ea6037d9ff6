"""Frames and cycle reports of a scene, from the model or the RTL.

An *engine* runs a frame's command stream: ``model`` (NumPy,
:func:`hshade.model.shader.shade`) or ``rtl`` (the Amaranth simulator,
:func:`hshade.sim.shader_sim.run_shader`). Both return a :class:`Frame`.
"""

import math
from dataclasses import dataclass

import numpy as np

from ..model.host import quantize
from ..model.light import LightSetup
from ..model.scene import auto_threshold, get_scene
from ..model.shader import ShaderParams, frame_commands, shade, shade_geometry
from ..model.vertex import MODE_NAMES


__all__ = ["MODES", "ENGINES", "Frame", "prepare", "run_frame", "report"]

MODES = {name: number for number, name in MODE_NAMES.items()}
ENGINES = ("model", "rtl", "verilator")
PAPER_CLOCK_MHZ = 68.9


@dataclass
class Frame:
    """One rendered frame: the image (height, width, 3) uint8, the depth
    buffer, every fragment, and per polygon whether it was shaded Phong
    (``None`` where an engine cannot see it: a polygon without fragments in
    the Verilator engine). ``phong_polygons`` is the module's own count
    (its status counter), so it covers those polygons too."""
    rgb: np.ndarray
    depth: np.ndarray
    fragments: list
    phong: list
    phong_polygons: int
    run: object = None          # the RTL run (cycle stamps), if any
    commands: list = None

    @property
    def polygons(self):
        return len(self.phong)


def prepare(scene_spec, mode, size=None):
    """The scene, its configuration and the command stream of one frame.
    ``scene_spec``: a built-in scene's name, a scene file's path, or a
    :class:`~hshade.model.scene.Scene` (built for its own size: a ``size``
    other than it raises ``ValueError``)."""
    scene, setup, quantized = _prepare_geometry(scene_spec, mode, size)
    return scene, setup, frame_commands(quantized, MODES[mode], setup)


def _prepare_geometry(scene_spec, mode, size=None):
    """:func:`prepare` up to the host's arrays: the scene, its
    configuration and its :class:`~hshade.model.host.QuantizedGeometry`."""
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; choose from {', '.join(MODES)}")
    scene = get_scene(scene_spec, size)
    setup = LightSetup.from_lighting(scene.lighting, threshold=threshold_of(scene.lighting))
    return scene, setup, quantize(scene.geometry)


def threshold_of(lighting):
    """The H-test threshold T: the scene's, or derived from its material."""
    return lighting.threshold if lighting.threshold is not None else auto_threshold(lighting)


def _image_of(buffers):
    return np.asarray(buffers, dtype=np.uint8)


def run_frame(scene_spec, mode, engine, *, size=None, vcd=None, progress=False, stall=0.0,
              seed=0):
    """Render one frame of ``scene_spec`` (as :func:`prepare` takes it) in
    ``mode`` with ``engine``. The model shades the host's arrays at once
    (:func:`~hshade.model.shader.shade_geometry`, the same frame as its
    command stream gives)."""
    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}; choose from {', '.join(ENGINES)}")
    scene, setup, quantized = _prepare_geometry(scene_spec, mode, size)
    commands = frame_commands(quantized, MODES[mode], setup)
    params = ShaderParams.of(scene)
    if engine == "model":
        result = shade_geometry(quantized, MODES[mode], setup, params)
        return Frame(rgb=_image_of(result.buffers.rgb), depth=result.buffers.depth,
                     fragments=result.fragments, phong=result.phong,
                     phong_polygons=result.phong_polygons, commands=commands)
    commands = commands + [{"op": 3, "body": {}}]        # READ_OUT
    run = _run_engine(engine, commands, scene, params, stall=stall, seed=seed, vcd=vcd,
                      progress=progress, name=f"{scene.name}_{mode}")
    rgb = np.zeros((params.height, params.width, 3), np.uint8)
    depth = np.zeros((params.height, params.width), np.int64)
    for word in run.frames:
        rgb[word["y"], word["x"]] = word["rgb"]
        depth[word["y"], word["x"]] = word["z"]
    return Frame(rgb=rgb, depth=depth, fragments=run.fragments, phong=_decisions(run, commands),
                 phong_polygons=run.status["phong_polygons"], run=run, commands=commands)


def _run_engine(engine, commands, scene, params, *, stall=0.0, seed=0, vcd=None,
                progress=False, name="frame"):
    """The command stream through a cycle-accurate engine: a ShaderRun."""
    if engine == "verilator":
        if vcd:
            raise ValueError("--vcd needs the rtl engine")
        from .verilator_shader import run_verilated_shader
        return run_verilated_shader(commands, width=params.width, height=params.height,
                                    stall=stall, seed=seed)
    from ..hdl.shader import ShadingModule
    from .shader_sim import run_shader
    dut = ShadingModule(width=params.width, height=params.height)
    return run_shader(dut, commands, stall=stall, seed=seed, vcd=vcd, progress=progress,
                      name=name, n_fragments=_pixels_estimate(scene))


def _decisions(run, commands):
    """Per polygon, whether it was shaded Phong: the vertex stage's decision
    as the Amaranth simulation watched it, or else from the ``phong`` bit of
    its fragments (None for a polygon without fragments)."""
    if run.phong:
        return run.phong
    count = sum(1 for c in commands if c["op"] == 1)
    seen = {}
    for frag in run.fragments:
        seen.setdefault(frag["poly"], bool(frag["phong"]))
    return [seen.get(p & 0xFFFF) for p in range(count)]


def _pixels_estimate(scene):
    """For the progress bar only."""
    return int(scene.size * scene.size * 0.6)


def report(scene_spec, mode, engine="rtl", *, size=None, clock_mhz=PAPER_CLOCK_MHZ,
           progress=False):
    """The per-polygon cycle table and the summary of ``hshade report``."""
    if engine == "model":
        raise ValueError("report needs a cycle-accurate engine: --engine rtl")
    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}; choose from {', '.join(ENGINES)}")
    if (isinstance(clock_mhz, bool) or not isinstance(clock_mhz, (int, float))
            or not (math.isfinite(clock_mhz) and clock_mhz > 0)):
        # the rates scale with it: a NaN would reach the JSON, which has none
        raise ValueError(f"clock_mhz must be a positive finite number, not {clock_mhz!r}")
    from ..hdl.shader import PIXEL_INTERVAL
    from .shader_sim import polygon_report
    scene, setup, commands = prepare(scene_spec, mode, size)
    params = ShaderParams(width=scene.size, height=scene.size)
    model = shade(commands, params)
    run = _run_engine(engine, commands, scene, params, progress=progress,
                      name=f"{scene.name}_{mode}")
    if run.fragments != model.fragments:
        raise RuntimeError("the RTL's fragments differ from the model's; run the cosim tests")
    decisions = _decisions(run, commands)
    modes = [None if p is None else "phong" if p else "flat" if mode == "flat" else "gouraud"
             for p in decisions]
    rows = polygon_report(commands, run, modes, interval=PIXEL_INTERVAL)
    start = run.cmd_cycles[0]
    end = run.frag_cycles[-1] + 1 if run.frag_cycles else start
    total = end - start
    pixels = len(run.fragments)
    hz = clock_mhz * 1e6
    summary = {
        "scene": scene.name, "mode": mode, "engine": engine, "size": scene.size,
        "polygons": rows,
        "total_cycles": total,
        "pixels": pixels,
        "cycles_per_pixel": total / pixels if pixels else None,
        "phong_polygons": run.status["phong_polygons"],
        "clock_mhz": clock_mhz,
        "polygons_per_s": len(rows) * hz / total if total else None,
        "pixels_per_s": pixels * hz / total if total else None,
        "status": run.status,
    }
    if scene.name == "square10":
        summary["cycles_per_square"] = total / 16
    return summary
