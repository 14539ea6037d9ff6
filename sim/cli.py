"""The ``hshade`` command line.

Every error a user can cause (a bad parameter, an unknown unit, a file that
cannot be written) ends with one line on stderr and exit code 2.
"""

import argparse
import json
import os
import re
import sys


__all__ = ["main"]


class UsageError(Exception):
    """A problem with what the user asked for: one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(message)


def _module_name(path, unit):
    """The output file's stem, so that the module and its file agree (as
    Verilator's DECLFILENAME asks), when the stem is a Verilog identifier."""
    stem = os.path.splitext(os.path.basename(path))[0]
    return stem if re.fullmatch(r"[A-Za-z_][A-Za-z0-9_$]*", stem) else f"hshade_{unit}"


def _cmd_generate(args):
    from .units import build_unit, parse_params
    from .verilog import to_verilog
    unit = build_unit(args.unit, parse_params(args.param))
    text = to_verilog(unit, name=args.name or _module_name(args.output, args.unit))
    try:
        with open(args.output, "w") as f:
            f.write(text)
    except OSError as exc:
        raise UsageError(f"cannot write {args.output}: {exc.strerror}") from None
    print(f"wrote {args.output} ({args.unit}, latency {unit.latency} cycles)")


def _format_accuracy(figures):
    rows = [("unit", "max abs err", "max rel err", "log2(rel)", "samples")]
    def add(name, fig):
        import math
        rows.append((name, f"{fig['max_abs_err']:.3e}", f"{fig['max_rel_err']:.3e}",
                     f"{math.log2(fig['max_rel_err']):.2f}", f"{fig['samples']:,}"))
    for name in ("log2", "exp2", "divider", "power"):
        add(name, figures[name])
    for name, fig in figures["mitchell"].items():
        add(f"mitchell {name}", fig)
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                               for i, (c, w) in enumerate(zip(r, widths))) for r in rows)


def _cmd_accuracy(args):
    from ..model.accuracy import arithmetic_accuracy
    figures = arithmetic_accuracy()
    if args.json:
        print(json.dumps(figures, indent=2))
    else:
        print(_format_accuracy(figures))
        print(f"power: absolute error in units of full scale (1.0), worst at "
              f"n = {figures['power']['worst_n']}; {figures['power']['max_abs_err'] * 512:.2f}/512")


def _cmd_synth(args):
    from .synth import synthesize, SynthError
    from .units import build_unit, parse_params
    unit = build_unit(args.unit, parse_params(args.param))
    try:
        figures = synthesize(unit, device=args.device, freq_mhz=args.freq, seed=args.seed)
    except SynthError as exc:
        raise UsageError(str(exc).splitlines()[0]) from None
    figures["unit"] = args.unit
    if args.json:
        print(json.dumps(figures, indent=2))
    else:
        print(f"{args.unit} on {figures['device']}: Fmax {figures['fmax_mhz']:.1f} MHz, "
              f"{figures['lut4']} LUT4, {figures['ff']} FF, {figures['dsp']} DSP, "
              f"{figures['bram']} BRAM (registered I/O, seed {args.seed})")


def build_parser():
    parser = _Parser(prog="hshade", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    gen = sub.add_parser("generate", help="write the Verilog of a unit")
    from .units import UNITS
    gen.add_argument("--unit", required=True, choices=list(UNITS), metavar="NAME",
                     help=f"one of: {', '.join(UNITS)}")
    gen.add_argument("-o", "--output", required=True, metavar="FILE")
    gen.add_argument("--param", action="append", metavar="KEY=VALUE",
                     help="a constructor parameter of the unit (repeatable)")
    gen.add_argument("--name", help="Verilog module name (default: the output file's stem)")
    gen.set_defaults(func=_cmd_generate)

    syn = sub.add_parser("synth", help="synthesize, place and route: Fmax and resources")
    syn.add_argument("--unit", default="divider", choices=list(UNITS), metavar="NAME")
    syn.add_argument("--device", default="ecp5-25k", choices=["ecp5-25k", "ice40-up5k"])
    syn.add_argument("--param", action="append", metavar="KEY=VALUE")
    syn.add_argument("--freq", type=float, default=100.0, help="target MHz (default 100)")
    syn.add_argument("--seed", type=int, default=1, help="placer seed (default 1)")
    syn.add_argument("--json", action="store_true", help="print JSON")
    syn.set_defaults(func=_cmd_synth)

    acc = sub.add_parser("accuracy", help="measure the arithmetic units against float64")
    acc.add_argument("--json", action="store_true", help="print JSON")
    acc.set_defaults(func=_cmd_accuracy)
    return parser


def main(argv=None):
    try:
        args = build_parser().parse_args(argv)
        args.func(args)
    except (UsageError, ValueError, TypeError) as exc:
        print(f"hshade: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
