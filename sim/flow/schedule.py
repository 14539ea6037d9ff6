"""The schedule of a unit's pipeline, by name: what ``hshade schedule
--unit NAME`` prints, and the step tables of ``docs/`` are made of.

:func:`schedule` builds the unit (:func:`~hshade.sim.flow.units.build_unit`) and
reads its schedule from the pipeline builder
(:func:`~hshade.hdl.pipeline.schedule_of`): the latency, each step with the
registers made there, the delay lines, the registers of held values.
Two schedules are put together from others: the set-up's, from its two
stages (:func:`setup_schedule`), and the whole module's, from its units'
latencies (:func:`shader_schedule`).
:func:`format_schedule` is its text form. ``python -m hshade.sim.flow.schedule
--docs`` rewrites the marked schedule blocks of ``docs/`` from it
(``tests/test_schedule.py`` checks that they are current).
"""

import gc
import pathlib
import re
import sys
import textwrap
import warnings

from amaranth.hdl import UnusedElaboratable
from amaranth.lib import stream

from ...formats import MODE_NAMES, RASTER_LANES
from ...hdl.pipeline import measure, schedule_of
from ...hdl.layouts import Mode, PASSES
from ...hdl.raster import build_setup, record_layout, screen_triangle_layout
from ...hdl.skid import SkidBuffer
from ...hdl.vertex import FIFO_LATENCY
from .units import ParameterError, UNITS, build_unit, parse_params


__all__ = ["SCHEDULED_UNITS", "schedule", "setup_schedule", "shader_schedule",
           "format_schedule", "DOC_BLOCK", "doc_blocks", "update_docs"]

#: Width of the text form's lines.
LINE_WIDTH = 96

#: The units with a schedule: those whose pipelines the builder places; the
#: set-up, whose two stages it places (:func:`setup_schedule`); and the
#: whole module, whose units' latencies add up to its own
#: (:func:`shader_schedule`). The span walker and the depth unit are not
#: global-stall pipelines (each step has its own valid bit and free), so
#: ``raster`` and ``depth`` have none; their latencies are measured by
#: ``tests/test_raster.py`` and ``tests/test_depth.py``.
SCHEDULED_UNITS = ("log2", "exp2", "divider", "power", "light", "setup", "shader")


def schedule(unit_name, params=None):
    """``{"unit", "params", "latency", "steps", "delays", "held"}`` of unit
    ``unit_name`` built with ``params`` (see
    :meth:`~hshade.hdl.pipeline.Stage.schedule`; the set-up's and the
    whole module's also have ``notes``, and the module's
    ``latency_by_mode``). Raises :class:`~hshade.sim.flow.units.ParameterError`
    for a unit without one."""
    if unit_name not in SCHEDULED_UNITS and unit_name in _unit_names():
        raise ParameterError(f"unit {unit_name!r} has no schedule: its steps are counted by "
                             f"hand (units with one: {', '.join(SCHEDULED_UNITS)})")
    params = dict(params or {})
    with warnings.catch_warnings():
        # the unit is built to be measured, not elaborated: collected here
        warnings.simplefilter("ignore", UnusedElaboratable)
        unit = build_unit(unit_name, params)
        result = _COMPOSED.get(unit_name, schedule_of)(unit)
        del unit
        gc.collect()
    return {"unit": unit_name, "params": params, **{k: v for k, v in result.items()
                                                    if k != "unit"}}


# -- the set-up: its two stages, one after the other -----------------------------

def _shifted(sched, offset, prefix):
    """The rows and delays of a stage's schedule (:func:`schedule_of`),
    ``offset`` steps later, the rows' names prefixed."""
    steps = [{**r, "step": r["step"] + offset, "name": prefix + (r["name"] or "-")}
             for r in sched["steps"]]
    delays = [{**d, "from": None if d["from"] is None else d["from"] + offset,
               "to": None if d["to"] is None else d["to"] + offset} for d in sched["delays"]]
    return steps, delays


def setup_schedule(unit):
    """The schedule of a :class:`~hshade.hdl.raster.TriangleSetup`, its steps
    counted in cycles from the triangle taken: the triangle stage's steps;
    the issue of lane 0 into the lane stage's input register (that stage's
    step 0), a cycle after the triangle's last step; the lane stage's steps
    as lane 0 passes them; lane 7 at the lane stage's last step,
    ``RASTER_LANES - 1`` cycles behind lane 0; the record register, which
    lane 7 completes. Both stages' schedules are the builder's
    (:func:`~hshade.hdl.pipeline.schedule_of` of the stages of
    :func:`~hshade.hdl.raster.build_setup`), and the last row is at the
    unit's latency (:func:`~hshade.hdl.raster.setup_latency` of them)."""
    cfg = unit.cfg
    built = measure(lambda m: build_setup(m, cfg, stream.Signature(screen_triangle_layout(cfg)).create(),
                                          stream.Signature(record_layout(cfg)).create()))
    tri, lanes = schedule_of(built.triangle), schedule_of(built.lanes)
    issue = tri["latency"] + 1                      # lane 0 at the lane stage's step 0
    last = issue + lanes["latency"] + RASTER_LANES - 1
    record = last + 1
    if record != unit.latency:
        raise AssertionError(f"setup: the record at cycle {record}, the latency is "
                             f"{unit.latency}")
    tri_steps, tri_delays = _shifted(tri, 0, "triangle.")
    lane_steps, lane_delays = _shifted(lanes, issue, "lanes.")
    steps = (tri_steps
             + [{"step": issue, "name": "lanes.issue",
                 "values": ["lane 0 in the issue registers (the lane stage's step 0)"]}]
             + lane_steps
             + [{"step": last, "name": "lanes.last",
                 "values": [f"lane {RASTER_LANES - 1} at the lane stage's step "
                            f"{lanes['latency']}"]},
                {"step": record, "name": "record",
                 "values": ["rec (the lanes gathered, lane by lane)", "o.valid"]}])
    notes = [f"lanes: lane 0's cycles; lanes 1..{RASTER_LANES - 1} follow one a cycle (the "
             f"triangle held at step {tri['latency']})",
             f"one triangle every {unit.initiation_interval} cycles"]
    return {"unit": type(unit).__name__, "latency": record, "steps": steps,
            "delays": tri_delays + lane_delays, "held": tri["held"] + lanes["held"],
            "notes": notes}


# -- the whole module: its units, one after the other ----------------------------

def shader_schedule(unit):
    """The schedule of a :class:`~hshade.hdl.shader.ShadingModule`: a row
    for each unit on the way from ``cmd`` to ``frag``, at the cycle its
    output is valid, counted from a Phong TRIANGLE command taken by an idle
    module, for a triangle whose first row has a pixel; the last row's
    cycle is the latency, to the first fragment valid on ``frag``. Each
    figure is the unit's own ``latency`` (the vertex stage's
    :meth:`~hshade.hdl.vertex.VertexStage.latency_of`). ``latency_by_mode``:
    that latency for each mode; flat, Gouraud and H-test triangles take the
    vertex stage's light passes first."""
    vertex, raster, light, depth = unit.vertex, unit.raster, unit.pixel_light, unit.depth
    rows, at = [], 0

    def row(name, cycles, *values):
        nonlocal at
        at += cycles
        rows.append({"step": at, "name": name, "values": list(values)})

    row("decoder", 0, "the TRIANGLE command taken into the vertex stage")
    phong = vertex.latency_of(Mode.PHONG)
    row("vertex", phong, f"Phong: no light pass; the FIFO ({FIFO_LATENCY}), the "
        f"output register (1)")

    def skid(name):
        row(name, SkidBuffer.latency, f"latency {SkidBuffer.latency}")

    skid("tri_skid")
    row("raster.setup", raster.setup_latency,
        f"the record (latency {raster.setup_latency}: hshade schedule --unit setup)")
    walker = raster.latency - raster.setup_latency
    row("raster.walker", walker, f"the first fragment (latency {walker}), the first row "
        f"having a pixel")
    skid("raster_skid")
    to_light = at - phong    # from the vertex stage's output to the pixel light unit
    row("pixel_light", light.latency,
        f"lit (latency {light.latency}{', normalize' if light.cfg.normalize else ''}; "
        f"takes a normal every {light.initiation_interval} cycles)")
    skid("lit_skid")
    row("depth", depth.latency, f"depth-tested (latency {depth.latency}), on frag (with its "
        f"polygon id from the FIFO beside the depth unit)")
    by_mode, parts = _latency_by_mode(vertex, light, at - phong, to_light)
    notes = _shader_notes(unit, by_mode, parts)
    return {"unit": type(unit).__name__, "latency": at, "steps": rows, "delays": [],
            "held": [], "latency_by_mode": by_mode, "notes": notes}


#: The cycle after reset at which the figures' TRIANGLE is taken: right
#: after a CONFIG, as tests/test_schedule.py measures them.
TAKEN_AT = 1


def _phase_wait(light, cycle):
    """Cycles a normal reaching ``light`` at ``cycle`` after reset waits
    for its phase: the unit takes one only on cycles that are a multiple of
    its initiation interval, its phase counting from reset."""
    return -cycle % light.initiation_interval


def _latency_by_mode(vertex, light, after_vertex, to_light):
    """Each mode's latency, by name, and its parts: the vertex stage's
    latency for the mode, ``after_vertex`` cycles after it (``to_light`` of
    them to the pixel light unit), and the first pixel's wait there for the
    unit's phase."""
    by_mode, parts = {}, {}
    for mode, name in sorted(MODE_NAMES.items()):
        stage = vertex.latency_of(mode)
        wait = _phase_wait(light, TAKEN_AT + stage + to_light)
        by_mode[name], parts[name] = stage + after_vertex + wait, (stage, wait)
    return by_mode, parts


def _shader_notes(unit, by_mode, parts):
    """The notes of :func:`shader_schedule`: the modes' latencies
    (``by_mode``) with their light passes and ``parts``, each mode's vertex
    stage latency and its first pixel's wait for the pixel unit's phase;
    the light units' phase; the shared unit."""
    others = {}
    for mode, name in sorted(MODE_NAMES.items()):
        if mode != Mode.PHONG.value:
            others.setdefault((by_mode[name], PASSES[Mode(mode)], *parts[name]),
                              []).append(name)
    notes = ["the latency is a Phong triangle's; " + "; ".join(
        f"{' and '.join(names)}: {cycles}, the vertex stage's {stage} with {passes} light "
        f"pass{'es' if passes > 1 else ''} first" + (f", {wait} for the phase" if wait else "")
        for (cycles, passes, stage, wait), names in sorted(others.items())),
        "a light unit takes a normal only on even cycles of its phase, which toggles on "
        "every cycle from reset: a normal that reaches one on an odd cycle waits a cycle; "
        f"these figures are a TRIANGLE's taken at cycle {TAKEN_AT} after reset, right after "
        "a CONFIG, and count its first pixel's wait (one taken a cycle later may wait a "
        "cycle more or less)"]
    if unit.light_units == 1:
        notes.append("one light unit (light_units=1): the vertex stage's passes go through "
                     "the pixels' unit, and their results wait in the vertex stage's result "
                     f"FIFO ({unit.vertex.result_slots} slots, a cycle); a pixel waits while "
                     "a pass goes in")
    return notes


#: The units whose schedule is put together here, not read from one stage.
_COMPOSED = {"setup": setup_schedule, "shader": shader_schedule}


def _unit_names():
    return UNITS


def _segments(delays):
    """The delay lines as text, one per value: ``name: 1 -> 9 (ring) -> 10``."""
    lines, ends = {}, {}
    for d in delays:
        path = lines.setdefault(d["value"], [d["from"]])
        if ends.get(d["value"], d["from"]) != d["from"]:   # a segment from an earlier tap
            path.append(f"| {d['from']}")
        path.append(f"{d['to']}{' (ring)' if d['ring'] else ''}")
        ends[d["value"]] = d["to"]
    return [f"{name}: {' -> '.join(str(p) for p in path).replace('-> |', '|')}"
            for name, path in lines.items()]


def _param_text(key, value):
    """``key=value`` as ``--param`` takes it (true/false for a bool)."""
    return f"{key}={str(value).lower() if isinstance(value, bool) else value}"


def format_schedule(sched, *, delays=True):
    """The text of ``hshade schedule``: a header with the latency, one row
    per step (its number, its name, what is made there), then the delay
    lines and the held registers (without them for ``delays=False``)."""
    params = " ".join(_param_text(k, v) for k, v in sched["params"].items())
    head = f"{sched['unit']}{' ' + params if params else ''}: latency {sched['latency']}"
    rows = [(str(r["step"]), r["name"] or "-", ", ".join(r["values"]) or "-")
            for r in sched["steps"]]
    width = max(len(n) for _, n, _ in rows)
    indent = 4 + 2 + width + 2
    lines = [head, f"{'step':>4}  {'name':{width}}  made there"]
    for step, name, values in rows:
        # long lists wrapped under their column, so that the docs can quote them
        wrapped = textwrap.wrap(values, max(40, LINE_WIDTH - indent), break_on_hyphens=False)
        lines.append(f"{step:>4}  {name:{width}}  {wrapped[0]}")
        lines += [" " * indent + more for more in wrapped[1:]]
    if delays and sched["delays"]:
        lines += ["delays (value: from step -> to step)"]
        lines += [f"  {line}" for line in _segments(sched["delays"])]
    if delays and sched["held"]:
        lines += [f"held: {', '.join(sched['held'])}"]
    for note in sched.get("notes", ()):
        lines += textwrap.wrap(note, LINE_WIDTH, initial_indent="note: ", subsequent_indent="  ",
                               break_on_hyphens=False)
    return "\n".join(lines)


# -- the docs' schedule blocks -------------------------------------------------

#: A block of ``docs/``: ``<!-- schedule: UNIT [KEY=VALUE ...] -->``, a
#: fenced block with the schedule's steps, ``<!-- /schedule -->``.
DOC_BLOCK = re.compile(r"(<!-- schedule: (\S+)((?: \S+=\S+)*) -->\n)(.*?)(<!-- /schedule -->)",
                       re.S)


def _doc_params(text):
    return parse_params(text.split())


def doc_blocks(text):
    """``[(unit, params, quoted text)]`` of the schedule blocks in ``text``."""
    return [(m.group(2), _doc_params(m.group(3)), m.group(4)) for m in DOC_BLOCK.finditer(text)]


def doc_block_text(unit, params):
    """What a schedule block of ``docs/`` holds: the command and its steps
    (no delay lines: the docs describe those in words)."""
    args = "".join(f" --param {_param_text(k, v)}" for k, v in params.items())
    body = format_schedule(schedule(unit, params), delays=False)
    return f"```text\n$ hshade schedule --unit {unit}{args}\n{body}\n```\n"


def update_docs(paths):
    """Rewrite the schedule blocks of the files ``paths``; return the ones
    changed."""
    changed = []
    for path in map(pathlib.Path, paths):
        text = path.read_text()
        new = DOC_BLOCK.sub(lambda m: m.group(1) + doc_block_text(m.group(2),
                                                                  _doc_params(m.group(3)))
                            + m.group(5), text)
        if new != text:
            path.write_text(new)
            changed.append(str(path))
    return changed


#: The documents with schedule blocks.
DOCS = ("docs/arithmetic.md", "docs/light.md", "docs/raster.md", "docs/shader.md")


if __name__ == "__main__":
    if sys.argv[1:] != ["--docs"]:
        sys.exit("usage: python -m hshade.sim.flow.schedule --docs   (rewrites the schedule blocks "
                 "of " + ", ".join(DOCS) + ")")
    root = pathlib.Path(__file__).resolve().parents[2]
    for path in update_docs([root / d for d in DOCS]) or ["no block changed"]:
        print(path)
