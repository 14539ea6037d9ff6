"""The generated Verilog: written by the CLI, lint-clean under Verilator."""

import pytest

from hshade.sim.cli import main
from hshade.sim.units import UNITS
from hshade.sim.verilog import lint


@pytest.mark.parametrize("unit", list(UNITS))
def test_generate_and_lint(unit, tmp_path):
    out = tmp_path / f"{unit}.v"
    assert main(["generate", "--unit", unit, "-o", str(out)]) == 0
    assert f"module {unit}(" in out.read_text()    # named after its file
    ok, messages = lint(out, top=unit)
    assert ok, messages


def test_generate_with_params_and_lint(tmp_path):
    out = tmp_path / "div-10.v"      # not an identifier: the module gets the unit's name
    assert main(["generate", "--unit", "divider", "-o", str(out), "--param", "a_width=10",
                 "--param", "a_signed=false", "--param", "table_size=32"]) == 0
    named = tmp_path / "hshade_divider.v"
    out.rename(named)
    ok, messages = lint(named, top="hshade_divider")
    assert ok, messages
