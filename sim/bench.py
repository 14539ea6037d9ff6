"""``hshade bench sim``: how fast each engine simulates the same frame.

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

from ..model.shader import ShaderParams, shade
from .render import prepare


__all__ = ["bench_sim"]


def bench_sim(scene="sphere", mode="phong", size=64, repeat=100, runs=3):
    """Each engine's figure is its fastest of ``runs`` runs (the shared
    machine's other work only ever slows a run down)."""
    if not isinstance(runs, int) or runs < 1:
        raise ValueError(f"runs must be a positive integer, not {runs!r}")
    from ..hdl.shader import ShadingModule
    from .shader_sim import run_shader
    from .verilator_shader import run_verilated_shader, verilog_of
    sc, _, commands = prepare(scene, mode, size)
    params = ShaderParams(width=sc.size, height=sc.size)

    start = time.perf_counter()
    model = shade(commands, params)
    model_s = time.perf_counter() - start

    pysims = [run_shader(ShadingModule(width=sc.size, height=sc.size), commands)
              for _ in range(runs)]
    pysim = min(pysims, key=lambda r: r.seconds)

    text = verilog_of(sc.size, sc.size)
    single = run_verilated_shader(commands, width=sc.size, height=sc.size, verilog_text=text)
    if (single.cycles, single.frag_cycles, single.fragments) != (
            pysim.cycles, pysim.frag_cycles, pysim.fragments):
        raise RuntimeError("the engines disagree on the frame or its cycles")
    # the same frame ``repeat`` times in one process, a run long enough
    # for the driver's clock
    run = min((run_verilated_shader(commands * repeat, width=sc.size, height=sc.size,
                                    verilog_text=text) for _ in range(runs)),
              key=lambda r: r.seconds)
    cycles, seconds = run.cycles, run.seconds
    return {
        "scene": sc.name, "mode": mode, "size": sc.size, "cycles": pysim.cycles,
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
