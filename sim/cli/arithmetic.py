"""The arithmetic units: ``accuracy`` (their error, and the rasterizer's,
against float64) and ``schedule`` (a unit's pipeline steps and latency)."""

import json
import math

from ...formats import RasterConfig
from ...model import raster
from ...model.accuracy import arithmetic_accuracy
from ...model.raster import ACCURACY_COUNT
from ..flow.schedule import SCHEDULED_UNITS, format_schedule, schedule
from ..flow.units import construct, parse_params
from .common import UsageError, check_int

# The work is called through its module (`raster.raster_error_figures`):
# the tests replace it there.

#: The most random triangles per viewport of ``accuracy --raster`` (the
#: default is 400; each is set up and walked by the model).
MAX_ACCURACY_COUNT = 100_000


def register(sub):
    """Add ``accuracy`` and ``schedule`` to ``sub``."""
    acc = sub.add_parser("accuracy", help="measure the arithmetic units against float64")
    acc.add_argument("--json", action="store_true", help="print JSON")
    acc.add_argument("--raster", action="store_true",
                     help="the rasterizer's interpolation error over the stated set of "
                          "triangles (docs/raster.md), per viewport and channel kind")
    acc.add_argument("--count", type=int, metavar="N",
                     help="with --raster: random triangles and steep ones per viewport "
                          "(default 400 each)")
    acc.add_argument("--param", action="append", metavar="KEY=VALUE",
                     help="with --raster: a rasterizer parameter, e.g. table_size=256")
    acc.set_defaults(func=_cmd_accuracy)

    sch = sub.add_parser("schedule", help="a unit's pipeline steps and latency, from its build")
    sch.add_argument("--unit", required=True, choices=list(SCHEDULED_UNITS), metavar="NAME",
                     help=f"one of: {', '.join(SCHEDULED_UNITS)}")
    sch.add_argument("--param", action="append", metavar="KEY=VALUE",
                     help="a constructor parameter of the unit (repeatable)")
    sch.add_argument("--json", action="store_true", help="print the schedule as JSON")
    sch.set_defaults(func=_cmd_schedule)


# -- accuracy -------------------------------------------------------------------

def _cmd_accuracy(args):
    if args.raster:
        count = ACCURACY_COUNT if args.count is None else args.count
        check_int("--count", count, 0, MAX_ACCURACY_COUNT)
        params = parse_params(args.param)
        construct(RasterConfig, params, what="raster")     # a bad --param, before the work
        figures = raster.raster_error_figures(count=count, **params)
        print(json.dumps(figures, indent=2) if args.json else _format_accuracy(figures))
        return
    if args.count is not None or args.param:
        raise UsageError("--count and --param go with --raster")
    figures = arithmetic_accuracy()
    if args.json:
        print(json.dumps(figures, indent=2))
    else:
        print(_format_accuracy(figures))
        print(f"power: absolute error in units of full scale (1.0), worst at "
              f"n = {figures['power']['worst_n']}; {figures['power']['max_abs_err'] * 512:.2f}/512")


def _format_accuracy(figures):
    """``hshade accuracy``'s tables, of the arithmetic units or (the
    figures of ``--raster``) of the rasterizer."""
    if "viewports" in figures:
        return _raster_table(figures)
    return _units_table(figures) + "\n" + _light_float_table(figures["light_float"])


def _raster_table(figures):
    """The table of ``hshade accuracy --raster``."""
    lo, hi = figures["reciprocal_error"]
    lines = ["rasterizer: interpolation error before rounding, in LSBs of the integer output, "
             "the largest over the stated set (docs/raster.md); bound: for any triangle",
             f"{'viewport':10} {'triangles':>9}  {'kind':6} {'max err':>8} {'bound':>7}  "
             f"{'worst triangle':16} {'pixel':12} {'rounded':>7}"]
    for vp in figures["viewports"]:
        for row, (kind, fig) in enumerate(vp["kinds"].items()):
            size = "x".join(map(str, vp["viewport"])) if row == 0 else ""
            count = vp["triangles"] if row == 0 else ""
            worst = fig["worst"] or {"label": "-", "pixel": "-"}
            pixel = "-" if worst["pixel"] == "-" else "({}, {})".format(*worst["pixel"])
            lines.append(f"{size:10} {count:>9}  {kind:6} {fig['max_err_lsb']:8.3f} "
                         f"{vp['bound_lsb'][kind]:7.3f}  {worst['label']:16} {pixel:12} "
                         f"{fig['max_out_err_lsb']:7.3f}")
    mismatches = sum(vp["coverage_mismatches"] for vp in figures["viewports"])
    lines += [f"rounded: after rounding and clamping, sampled (at most the error + 0.5); "
              f"count {figures['count']}, seed {figures['seed']}",
              f"reciprocal's relative error over every area: {lo:.3e} .. {hi:.3e}; "
              f"coverage: {mismatches} pixels differ from exact edge functions"]
    return "\n".join(lines)


def _units_table(figures):
    """Each arithmetic unit's largest error and the samples measured."""
    rows = [("unit", "max abs err", "max rel err", "log2(rel)", "samples")]

    def add(name, fig):
        rows.append((name, f"{fig['max_abs_err']:.3e}", f"{fig['max_rel_err']:.3e}",
                     f"{math.log2(fig['max_rel_err']):.2f}", f"{fig['samples']:,}"))
    for name in ("log2", "exp2", "divider", "power"):
        add(name, figures[name])
    for name, fig in figures["mitchell"].items():
        add(f"mitchell {name}", fig)
    add("light (LSB)", figures["light"])
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                               for i, (c, w) in enumerate(zip(r, widths))) for r in rows)


def _light_float_table(figures):
    """``light_float`` as text: the largest error per range of n, the worst
    n, and the exponents above 1 LSB."""
    ranges = ((1, 32), (33, 64), (65, 128), (129, 192), (193, 255))
    lines = ["light unit end to end from the float lighting (L, H rounded to unit length), "
             "against float64 Eq. 1, largest error in 8-bit LSB by n:",
             f"{'build':10} " + " ".join(f"{f'n {lo}-{hi}':>10}" for lo, hi in ranges)
             + f" {'worst n':>8}  above 1 LSB"]
    for name, fig in figures.items():
        by_n = dict(zip(fig["exponents"], fig["max_abs_err_by_n"]))
        cells = [max(v for n, v in by_n.items() if lo <= n <= hi) for lo, hi in ranges]
        above = [n for n, v in by_n.items() if v > 1]
        lines.append(f"{name:10} " + " ".join(f"{c:10.3f}" for c in cells)
                     + f" {fig['worst_n']:>8}  "
                     + (f"{len(above)} n, from n = {above[0]}" if above else "none"))
    return "\n".join(lines)


# -- schedule -------------------------------------------------------------------

def _cmd_schedule(args):
    sched = schedule(args.unit, parse_params(args.param))
    print(json.dumps(sched, indent=2) if args.json else format_schedule(sched))
