"""The schedule of a unit's pipeline, by name: what ``hshade schedule
--unit NAME`` prints, and the step tables of ``docs/`` are made of.

:func:`schedule` builds the unit (:func:`~hshade.sim.units.build_unit`) and
reads its schedule from the pipeline builder
(:func:`~hshade.hdl.pipeline.schedule_of`): the latency, each step with the
registers made there, the delay lines, the registers of held values.
:func:`format_schedule` is its text form. ``python -m hshade.sim.schedule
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

from ..hdl.pipeline import schedule_of
from .units import ParameterError, build_unit


__all__ = ["SCHEDULED_UNITS", "schedule", "format_schedule", "DOC_BLOCK", "doc_blocks",
           "update_docs"]

#: Width of the text form's lines.
LINE_WIDTH = 96

#: The units whose pipelines the builder places (the set-up, the rasterizer
#: and the whole module count their steps by hand, so far).
SCHEDULED_UNITS = ("log2", "exp2", "divider", "power", "light")


def schedule(unit_name, params=None):
    """``{"unit", "params", "latency", "steps", "delays", "held"}`` of unit
    ``unit_name`` built with ``params`` (see
    :meth:`~hshade.hdl.pipeline.Stage.schedule`). Raises
    :class:`~hshade.sim.units.ParameterError` for a unit without one."""
    if unit_name not in SCHEDULED_UNITS and unit_name in _unit_names():
        raise ParameterError(f"unit {unit_name!r} has no schedule: its steps are counted by "
                             f"hand (units with one: {', '.join(SCHEDULED_UNITS)})")
    params = dict(params or {})
    with warnings.catch_warnings():
        # the unit is built to be measured, not elaborated: collected here
        warnings.simplefilter("ignore", UnusedElaboratable)
        unit = build_unit(unit_name, params)
        result = schedule_of(unit)
        del unit
        gc.collect()
    return {"unit": unit_name, "params": params, **{k: v for k, v in result.items()
                                                    if k != "unit"}}


def _unit_names():
    from .units import UNITS
    return UNITS


def _segments(delays):
    """The delay lines as text, one per value: ``name: 1 -> 9 (ring) -> 10``."""
    lines = {}
    for d in delays:
        path = lines.setdefault(d["value"], [d["from"]])
        if path[-1] != d["from"]:           # a second segment from an earlier tap
            path.append(f"| {d['from']}")
        path.append(f"{d['to']}{' (ring)' if d['ring'] else ''}")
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
    return "\n".join(lines)


# -- the docs' schedule blocks -------------------------------------------------

#: A block of ``docs/``: ``<!-- schedule: UNIT [KEY=VALUE ...] -->``, a
#: fenced block with the schedule's steps, ``<!-- /schedule -->``.
DOC_BLOCK = re.compile(r"(<!-- schedule: (\S+)((?: \S+=\S+)*) -->\n)(.*?)(<!-- /schedule -->)",
                       re.S)


def _doc_params(text):
    from .units import parse_params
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
DOCS = ("docs/arithmetic.md", "docs/light.md")


if __name__ == "__main__":
    if sys.argv[1:] != ["--docs"]:
        sys.exit("usage: python -m hshade.sim.schedule --docs   (rewrites the schedule blocks "
                 "of " + ", ".join(DOCS) + ")")
    root = pathlib.Path(__file__).resolve().parent.parent
    for path in update_docs([root / d for d in DOCS]) or ["no block changed"]:
        print(path)
