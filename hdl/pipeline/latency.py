"""A unit's latency and schedule, read from a build of its datapath on a
throw-away module rather than typed in (:class:`~.steps.Stage`, "Steps")."""

from amaranth.hdl import Fragment, Module, Signal

from .steps import Stage


__all__ = ["measure", "schedule_of", "latency_of", "built_latency"]


def measure(build):
    """Run ``build(m)`` (which returns its :class:`Stage`) on a throw-away
    module and return the stage: its :attr:`~Stage.latency` and
    :meth:`~Stage.schedule`. The module is then elaborated (without a
    platform) so that nothing built in it warns as unused; a unit costs
    that elaboration twice, once here and once for real, some tens of
    milliseconds, and its latency is cached per configuration."""
    m = Module()
    stage = build(m)
    Fragment.get(m, None)
    return stage


def schedule_of(unit):
    """``{"unit", "latency", "steps", "delays", "held"}`` (see
    :meth:`Stage.schedule`) of a unit with a ``build(m,
    platform)`` method (every :class:`StreamPipeline`, the light unit), or
    of a :class:`Stage` already built."""
    stage = unit if isinstance(unit, Stage) else measure(lambda m: unit.build(m, None))
    name = "stage" if isinstance(unit, Stage) else type(unit).__name__
    return {"unit": name, "latency": stage.latency, **stage.schedule()}


def latency_of(datapath, *shapes):
    """The latency of ``datapath(stage, *inputs)`` (which returns a value
    or a tuple of values) for inputs of ``shapes`` at step 0, from a build
    on a throw-away module (:func:`measure`): for a module's public
    latency constant."""
    def build(m):
        stage = Stage(m, Signal(name="advance"))
        inputs = [stage.mark(Signal(shape, name=f"in{k}"), 0) for k, shape in enumerate(shapes)]
        out = datapath(stage, *inputs)
        stage.outputs(dict(enumerate(out if isinstance(out, tuple) else (out,))))
        return stage
    return measure(build).latency


#: (unit class, configuration) -> latency, for :func:`built_latency`.
_LATENCIES = {}


def built_latency(unit):
    """The latency of a unit with a ``build(m, platform)`` method, from a
    build on a throw-away module (:func:`measure`), once per class and
    configuration (``unit.cfg``, a frozen dataclass), or per unit for a
    unit without one."""
    cache, key = ((_LATENCIES, (type(unit), unit.cfg)) if hasattr(unit, "cfg")
                  else (unit.__dict__, "_built_latency"))
    if key not in cache:
        cache[key] = measure(lambda m: unit.build(m, None)).latency
    return cache[key]
