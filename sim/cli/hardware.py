"""``generate`` (a unit's Verilog, the module's C header) and ``synth``
(a unit placed and routed: Fmax and resources)."""

import json
import math
import os

from ...hdl.axis import AxiStreamShader
from ..flow import synth, units, verilog
from ..flow.synth import DEVICES, DSP_REGISTERS, LUT_MUL_WIDTH, SynthError
from ..flow.units import DEFAULT_UNIT, UNITS, construct, parse_params
from ..host.header import c_header
from .common import MAX_MHZ, UsageError, check_int, check_mhz, check_output, is_identifier

# The work is called through its module (`units.build_unit`,
# `synth.synthesize`, ...): the tests replace it there.

#: nextpnr reads its ``--seed`` as a C ``int``.
MAX_SEED = 2 ** 31 - 1

#: The module parameters the C header depends on.
HEADER_PARAMS = ("width", "height", "subpixel_bits")


def register(sub):
    """Add ``generate`` and ``synth`` to ``sub``."""
    gen = sub.add_parser("generate", help="write the Verilog of a unit")
    gen.add_argument("--unit", default=DEFAULT_UNIT, choices=list(UNITS), metavar="NAME",
                     help=f"one of: {', '.join(UNITS)} (default {DEFAULT_UNIT}, the whole module)")
    gen.add_argument("-o", "--output", metavar="FILE", help="the Verilog")
    gen.add_argument("--bus", choices=["native", "axi-stream"], default="native",
                     help="the whole module's ports: its streams (native, the default) or "
                          "AXI4-Stream (axi-stream, docs/axis.md)")
    gen.add_argument("--header", metavar="FILE",
                     help="write the C header of the command words and the fragment and "
                          "frame fields (docs/axis.md)")
    gen.add_argument("--param", action="append", metavar="KEY=VALUE",
                     help="a constructor parameter of the unit (repeatable)")
    gen.add_argument("--name", help="Verilog module name (default: the output file's stem)")
    gen.set_defaults(func=_cmd_generate)

    syn = sub.add_parser("synth", help="synthesize, place and route: Fmax and resources")
    syn.add_argument("--unit", default=DEFAULT_UNIT, choices=list(UNITS), metavar="NAME")
    syn.add_argument("--device", default="ecp5-25k", choices=list(DEVICES))
    syn.add_argument("--param", action="append", metavar="KEY=VALUE")
    syn.add_argument("--freq", type=float, default=100.0,
                     help=f"target MHz (default 100, at most {MAX_MHZ:g})")
    syn.add_argument("--seed", type=int, default=1, help="placer seed (default 1)")
    syn.add_argument("--lut-mul-width", type=int, default=LUT_MUL_WIDTH, metavar="BITS",
                     help="build a multiplier from logic, not a DSP block, when an operand "
                          f"is narrower than BITS (default {LUT_MUL_WIDTH}; 0: all in DSP)")
    syn.add_argument("--dsp-registers", choices=DSP_REGISTERS,
                     help="which registers of a light unit's multiplication go into its "
                          "MULT18X18D on ECP5: all, input (default), output, or none")
    syn.add_argument("--timeout", type=float, default=60.0, metavar="MINUTES",
                     help="stop a tool (yosys, nextpnr) that runs longer than this "
                          "(default 60; 0: no limit)")
    syn.add_argument("--keep", metavar="DIR",
                     help="keep the build (Verilog, netlist, yosys.log, nextpnr.log) in DIR")
    syn.add_argument("--json", action="store_true", help="print JSON")
    syn.set_defaults(func=_cmd_synth)


# -- generate -----------------------------------------------------------------

def _module_name(path, unit):
    """The output file's stem, so that the module and its file agree (as
    Verilator's DECLFILENAME asks), when the stem is a Verilog identifier."""
    stem = os.path.splitext(os.path.basename(path))[0]
    return stem if is_identifier(stem) else f"hshade_{unit}"


def _cmd_generate(args):
    if args.output is None and args.header is None:
        raise UsageError("generate writes -o FILE (Verilog), --header FILE (C header) or both")
    if args.name is not None and not is_identifier(args.name):
        raise UsageError(f"--name {args.name!r} is not a Verilog identifier (letters, digits, "
                         f"_ and $, not starting with a digit or $, not a keyword)")
    if args.bus == "axi-stream" and args.unit != "shader":
        raise UsageError(f"--bus axi-stream puts the whole module (--unit shader) behind "
                         f"AXI4-Stream ports, not --unit {args.unit}")
    if args.header is not None and args.unit != "shader":
        raise UsageError(f"--header writes the whole module's (--unit shader) command and "
                         f"output words, not --unit {args.unit}'s")
    for flag, path in (("-o", args.output), ("--header", args.header)):
        if path is not None:
            check_output(flag, path)
    params = parse_params(args.param)
    other = sorted(set(params) - set(HEADER_PARAMS))
    if args.output is None and other:
        raise UsageError(f"--header alone takes --param width, height and subpixel_bits only, "
                         f"not {other[0]}")
    if args.output is not None:
        _generate_verilog(args, params)
    if args.header is not None:
        _generate_header(args, params)


def _generate_verilog(args, params):
    if args.bus == "axi-stream":
        unit = construct(AxiStreamShader, params, what="shader --bus axi-stream")
    else:
        unit = units.build_unit(args.unit, params)
    text = verilog.to_verilog(unit, name=args.name or _module_name(args.output, args.unit))
    _write_text("-o", args.output, text)
    latency = getattr(unit, "latency", None)
    bus = ", AXI4-Stream ports" if args.bus == "axi-stream" else ""
    print(f"wrote {args.output} ({args.unit}{bus}" + (f", latency {latency} cycles)"
                                                        if latency is not None else ")"))


def _generate_header(args, params):
    # the fragment and frame fields depend on the viewport, the command
    # words on the positions' subpixel bits
    kept = {k: params[k] for k in HEADER_PARAMS if k in params}
    _write_text("--header", args.header, construct(c_header, kept, what="header"))
    print(f"wrote {args.header} (C header of the command words)")


def _write_text(flag, path, text):
    try:
        with open(path, "w") as f:
            f.write(text)
    except OSError as exc:
        raise UsageError(f"cannot write {path} ({flag}): {exc.strerror}") from None


# -- synth --------------------------------------------------------------------

def _check_synth(args):
    check_mhz("--freq", args.freq)
    check_int("--seed", args.seed, 0, MAX_SEED)
    check_int("--lut-mul-width", args.lut_mul_width, 0, 64)
    if not (math.isfinite(args.timeout) and args.timeout >= 0):
        raise UsageError(f"--timeout must be 0 or more minutes, not {args.timeout:g} "
                         f"(0: no limit)")
    has_dsp = DEVICES[args.device].has_dsp
    if args.dsp_registers is not None and not has_dsp:
        raise UsageError(f"--dsp-registers places registers in ECP5's MULT18X18D; "
                         f"{args.device} has no such block (Yosys infers its DSPs)")
    if args.keep is not None and (not args.keep or os.path.exists(args.keep)
                                  and not os.path.isdir(args.keep)):
        raise UsageError(f"--keep {args.keep!r} must name a folder, not a file")


def _cmd_synth(args):
    _check_synth(args)
    try:
        # before the unit is built: one built and not elaborated warns
        synth.check_tools(args.device)
        params = parse_params(args.param)
        unit = units.build_unit(args.unit, params)
        figures = synth.synthesize(unit, device=args.device, freq_mhz=args.freq,
                                   seed=args.seed, lut_mul_width=args.lut_mul_width,
                                   dsp_registers=args.dsp_registers or "input", keep=args.keep,
                                   timeout_min=args.timeout or None, name=args.unit)
    except SynthError as exc:
        raise UsageError(str(exc).splitlines()[0]) from None
    figures.update(unit=args.unit, params=params, seed=args.seed)
    if args.json:
        print(json.dumps(figures, indent=2))
    else:
        print(f"{args.unit} on {figures['device']}: Fmax {figures['fmax_mhz']:.1f} MHz, "
              f"{figures['lut4']} LUT4, {figures['ff']} FF, "
              f"{figures['dsp']} of {figures['dsp_available']} DSP, "
              f"{figures['bram']} BRAM; {figures['lut_multipliers']} multipliers in logic "
              f"(registered I/O, seed {args.seed})")
