"""``hshade bench sim``: how fast each engine simulates the same frame;
``hshade bench model``: how fast the model makes a frame, beside the
Verilator engine on the same frame.

Measured here, each time, on one scene's frame (``scene``, ``mode``,
``size``; ``cycles`` long in both engines, which are checked to give the same
fragments on the same cycles): the Amaranth simulator's and the Verilator
engine's simulated cycles per second, and the NumPy model's fragments per
second. Each engine is timed over its cycle loop alone: the Amaranth figure
is the wall time of ``Simulator.run()`` over the frame (not the
elaboration); the Verilator figure is the C++ driver's own clock over its
loop, one process simulating the same frame ``verilator_frames`` times in a
row (``verilator_cycles`` in all), its event lines written included (not
the process start, nor Python reading them back).
"""

import os
import platform
import time

from ...formats import ShaderConfig
from ...model.shader import frame_commands, shade, shade_geometry
from ..engines import select
from ..engines.verilator_shader import verilog_of
from ..host.commands import MODES, prepare, prepare_geometry


__all__ = ["bench_sim", "bench_model", "VERILATOR_MIN_PIXELS"]

#: ``bench model`` runs the Verilator engine over the frame as many times
#: in one process as make at least this many pixels (and at most 100
#: frames): a run long enough for the driver's clock.
VERILATOR_MIN_PIXELS = 200_000


def _size_of(scene):
    """The frame's size as the figures give it: N for N x N, else [width,
    height]."""
    return scene.width if scene.width == scene.height else [scene.width, scene.height]


def bench_sim(scene="sphere", mode="phong", size=64, repeat=100, runs=3):
    """Each engine's figure is its fastest of ``runs`` runs (the shared
    machine's other work only ever slows a run down)."""
    if not isinstance(runs, int) or runs < 1:
        raise ValueError(f"runs must be a positive integer, not {runs!r}")
    sc, _, commands = prepare(scene, mode, size)
    params = ShaderConfig(width=sc.width, height=sc.height)

    start = time.perf_counter()
    model = shade(commands, params)
    model_s = time.perf_counter() - start

    pysims = [select.run("rtl", commands, params) for _ in range(runs)]
    pysim = min(pysims, key=lambda r: r.seconds)

    text = verilog_of(params)
    single = select.run("verilator", commands, params, verilog_text=text)
    if (single.cycles, single.frag_cycles, single.fragments) != (
            pysim.cycles, pysim.frag_cycles, pysim.fragments):
        raise RuntimeError("the engines disagree on the frame or its cycles")
    # the same frame ``repeat`` times in one process, a run long enough
    # for the driver's clock
    run = min((select.run("verilator", commands * repeat, params, verilog_text=text)
               for _ in range(runs)),
              key=lambda r: r.seconds)
    cycles, seconds = run.cycles, run.seconds
    return {
        "scene": sc.name, "mode": mode, "size": _size_of(sc), "cycles": pysim.cycles,
        "fragments": len(model.fragments),
        "pysim_cycles_per_s": pysim.cycles / pysim.seconds,
        "verilator_cycles_per_s": cycles / seconds,
        "model_pixels_per_s": len(model.fragments) / model_s,
        "speedup": (cycles / seconds) / (pysim.cycles / pysim.seconds),
        "pysim_seconds": pysim.seconds,
        "runs": runs, "verilator_frames": repeat, "verilator_cycles": cycles,
        "verilator_seconds": seconds,
        "machine": f"{platform.machine()}, {_cpu_model()}, {os.cpu_count()} cores",
    }


def _cpu_model():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "cpu"


def bench_model(scene="sphere", mode="phong", size=None, runs=3, *, verilator=True):
    """The model's pixels (fragments) and triangles per second on one frame
    of ``scene`` (a name, a scene file or a Scene; ``size`` as
    :func:`~hshade.sim.render.prepare` takes it), and the Verilator
    engine's pixels per second on the same command stream, checked to give
    the same fragments.

    The model's time is the fastest of ``runs`` runs of
    :func:`~hshade.model.shader.shade_geometry` on the host's integer
    arrays: vertex stage, set-up, walker, pixel light unit and depth test
    to the final buffers and the fragment arrays (not the scene's
    projection and quantization, which are the host's, nor the fragment
    dicts, made only when asked for). The Verilator figure is the C++
    driver's clock over its cycle loop (as in :func:`bench_sim`), the frame
    repeated in one process to :data:`VERILATOR_MIN_PIXELS`; the fastest of
    ``runs``."""
    if not isinstance(runs, int) or isinstance(runs, bool) or runs < 1:
        raise ValueError(f"runs must be a positive integer, not {runs!r}")
    sc, setup, quantized = prepare_geometry(scene, mode, size)
    params = ShaderConfig.of(sc)
    seconds = None
    for _ in range(runs):
        start = time.perf_counter()
        model = shade_geometry(quantized, MODES[mode], setup, params)
        took = time.perf_counter() - start
        seconds = took if seconds is None else min(seconds, took)
    pixels, triangles = len(model.fragment_arrays), len(quantized)
    fig = {
        "scene": sc.name, "mode": mode, "size": _size_of(sc), "triangles": triangles,
        "pixels": pixels, "seconds": seconds,
        "pixels_per_s": pixels / seconds, "triangles_per_s": triangles / seconds,
        "runs": runs,
    }
    if verilator:
        commands = frame_commands(quantized, MODES[mode], setup)
        text = verilog_of(params)
        single = select.run("verilator", commands, params, verilog_text=text)
        if single.fragments != model.fragments:
            raise RuntimeError("the Verilator engine's fragments differ from the model's")
        frames = max(1, min(100, -(-VERILATOR_MIN_PIXELS // max(pixels, 1))))
        run = min((select.run("verilator", commands * frames, params, verilog_text=text)
                   for _ in range(runs)),
                  key=lambda r: r.seconds)
        fig.update({
            "verilator_pixels_per_s": pixels * frames / run.seconds,
            "verilator_triangles_per_s": triangles * frames / run.seconds,
            "verilator_seconds": run.seconds / frames,
            "verilator_frames": frames,
            "model_over_verilator": (pixels / seconds) / (pixels * frames / run.seconds),
        })
    fig["machine"] = f"{platform.machine()}, {_cpu_model()}, {os.cpu_count()} cores"
    return fig
