"""``hshade bench sim``: how fast each engine simulates the same frame.

Measured here, each time: the Amaranth simulator's and the Verilator
engine's simulated cycles per second (the simulation's own wall time; the
Verilator figure includes starting its process and printing its events, not
the cached build), and the NumPy model's fragments per second.
"""

import platform
import time

from ..model.shader import ShaderParams, shade
from .render import prepare


__all__ = ["bench_sim"]


def bench_sim(scene="sphere", mode="phong", size=64, repeat=20):
    from ..hdl.shader import ShadingModule
    from .shader_sim import run_shader
    from .verilator_shader import run_verilated_shader, verilog_of
    sc, _, commands = prepare(scene, mode, size)
    params = ShaderParams(width=sc.size, height=sc.size)

    start = time.perf_counter()
    model = shade(commands, params)
    model_s = time.perf_counter() - start

    pysim = run_shader(ShadingModule(width=sc.size, height=sc.size), commands)

    text = verilog_of(sc.size, sc.size)
    single = run_verilated_shader(commands, width=sc.size, height=sc.size, verilog_text=text)
    if single.cycles != pysim.cycles:
        raise RuntimeError("the engines disagree on the cycle count")
    # the same frame ``repeat`` times in one process, so that starting it
    # does not count against the simulator
    run = run_verilated_shader(commands * repeat, width=sc.size, height=sc.size,
                               verilog_text=text)
    cycles, seconds = run.cycles, run.seconds
    return {
        "scene": sc.name, "mode": mode, "size": sc.size, "cycles": pysim.cycles,
        "fragments": len(model.fragments),
        "pysim_cycles_per_s": pysim.cycles / pysim.seconds,
        "verilator_cycles_per_s": cycles / seconds,
        "model_pixels_per_s": len(model.fragments) / model_s,
        "speedup": (cycles / seconds) / (pysim.cycles / pysim.seconds),
        "machine": f"{platform.machine()}, {platform.processor() or 'cpu'}, "
                   f"{__import__('os').cpu_count()} cores",
    }
