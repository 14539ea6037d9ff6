"""The ``hshade`` command line.

Every error a user can cause (a bad flag value, parameter, scene file or
output path) ends with one line on stderr, naming the flag or file and the
value, and exit code 2, found before any work is done or any output
written. Anything else is a bug: its traceback and exit code 1.
"""

import os
import sys

import numpy as np

from ...model.fast import keep_freed_memory
from . import arithmetic, board, frames, hardware, quality, studies
from .common import USER_ERRORS, Parser, UsageError
# also importable from here: the tests check the keyword list and the
# accuracy tables
from .arithmetic import _format_accuracy
from .common import VERILOG_KEYWORDS


__all__ = ["main", "UsageError", "USER_ERRORS"]

#: The command modules, in the order ``hshade --help`` lists their commands.
COMMAND_MODULES = (hardware, frames, studies, quality, arithmetic, board)


def build_parser():
    """The ``hshade`` parser, each command module adding its commands."""
    parser = Parser(prog="hshade", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True
    for module in COMMAND_MODULES:
        module.register(sub)
    return parser


def _one_line(exc):
    return " ".join(str(exc).splitlines()) or type(exc).__name__


def main(argv=None):
    keep_freed_memory()          # the model's temporaries reuse pages (model/fast.py)
    try:
        args = build_parser().parse_args(argv)
        # the inputs are checked so that no floating-point fault can happen:
        # one that does is a bug, raised where it happens rather than warned
        # about and carried on as NaN (underflow to zero is harmless)
        with np.errstate(over="raise", divide="raise", invalid="raise"):
            args.func(args)
    except USER_ERRORS as exc:
        print(f"hshade: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader went away (`hshade schedule ... | head`): not an error;
        # stdout is pointed at /dev/null so that closing it at exit is quiet
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    return 0
