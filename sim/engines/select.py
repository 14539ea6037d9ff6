"""The engines behind one interface, chosen by name.

Each engine runs a command stream on the module of a
:class:`~hshade.formats.ShaderConfig` and returns a
:class:`~hshade.sim.engines.runs.ShaderRun`: the fragments, the read-out
words (flat, every READ_OUT's in order), the status counters, per polygon
its mode decision where the engine sees it, and the cycles (``None`` for
the model, which has none). ``model`` is NumPy
(:func:`hshade.model.shader.shade`), ``rtl`` the Amaranth simulator
(:func:`~hshade.sim.engines.shader_sim.run_shader`), ``verilator`` the
compiled Verilog (:func:`~hshade.sim.engines.verilator_shader.run_verilated_shader`).
Frames, reports, benches and studies run an engine through :func:`run`.
"""

from dataclasses import dataclass

from ...formats import ShaderConfig
from ...hdl.shader import ShadingModule
from ...model.shader import shade
from .runs import ShaderRun
from .shader_sim import run_shader
from .verilator_shader import run_verilated_shader


__all__ = ["Engine", "ENGINES", "engine_of", "run"]


@dataclass(frozen=True)
class Engine:
    """An engine: its name, whether it counts cycles, and its runner
    ``run(commands, cfg, **options) -> ShaderRun``."""
    name: str
    cycle_accurate: bool
    runner: object

    def run(self, commands, cfg=None, **options):
        return self.runner(commands, ShaderConfig.of(cfg), **options)


def _run_model(commands, cfg, *, vcd=None, stall=0.0, frame_stall=0.0, seed=0,
               max_cycles=None, name=None, progress=None, n_fragments=None):
    """The model's run as a ShaderRun. The options of the cycle-accurate
    engines are taken and have nothing to act on: stalls and seeds move
    cycles, of which the model has none."""
    if vcd:
        raise ValueError("--vcd needs the rtl engine")
    run = shade(commands, cfg)
    return ShaderRun(fragments=run.fragments, frames=[w for frame in run.frames for w in frame],
                     cycles=None, status={"phong_polygons": run.phong_polygons},
                     phong=list(run.phong))


def _run_rtl(commands, cfg, **options):
    return run_shader(ShadingModule(cfg), commands, **options)


def _run_verilator(commands, cfg, *, vcd=None, progress=None, n_fragments=None, **options):
    """Verilator's run: no waveform (the Amaranth simulator writes those)
    and no progress bar (a frame is seconds)."""
    if vcd:
        raise ValueError("--vcd needs the rtl engine")
    return run_verilated_shader(commands, cfg, **options)


#: The engines by name, in the order the CLI lists them.
ENGINES = {engine.name: engine for engine in (
    Engine("model", False, _run_model),
    Engine("rtl", True, _run_rtl),
    Engine("verilator", True, _run_verilator),
)}


def engine_of(name):
    """The engine called ``name``; a ``ValueError`` names the choices."""
    if name not in ENGINES:
        raise ValueError(f"unknown engine {name!r}; choose from {', '.join(ENGINES)}")
    return ENGINES[name]


def run(engine, commands, cfg=None, **options):
    """``commands`` through the engine named ``engine`` on the module of
    ``cfg`` (a ShaderConfig, or None: the default module). ``options`` are
    the engine's: ``stall``, ``frame_stall``, ``seed``, ``max_cycles``,
    ``name`` for the cycle-accurate ones; ``vcd``, ``progress`` and
    ``n_fragments`` (for the progress bar) for ``rtl``; ``verilog_text``
    for ``verilator``."""
    return engine_of(engine).run(commands, cfg, **options)
