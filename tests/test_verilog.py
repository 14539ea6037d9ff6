"""The generated Verilog: written by the CLI, lint-clean under Verilator."""

import re

import pytest

from hshade.sim.cli import main
from hshade.sim.flow.units import UNITS
from hshade.sim.flow.verilog import lint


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


def test_generate_axi_stream_and_lint(tmp_path):
    """``--bus axi-stream``: the whole module behind AXI4-Stream ports, by
    their AXI names, lint-clean."""
    out = tmp_path / "hshade_axis.v"
    assert main(["generate", "--bus", "axi-stream", "-o", str(out),
                 "--param", "width=16", "--param", "height=16"]) == 0
    text = out.read_text()
    for port in ("s_axis_cmd_tdata", "s_axis_cmd_tvalid", "s_axis_cmd_tready", "s_axis_cmd_tlast",
                 "m_axis_frag_tdata", "m_axis_frag_tlast", "m_axis_frame_tvalid",
                 "m_axis_frame_tready"):
        assert re.search(rf"^\s*(input|output) (\[\d+:0\] )?{port};", text, re.M), port
    ok, messages = lint(out, top="hshade_axis")
    assert ok, messages


def test_generate_header(tmp_path):
    from hshade.sim.host.header import c_header
    out = tmp_path / "shader.h"
    assert main(["generate", "--header", str(out)]) == 0
    assert out.read_text() == c_header()
    # the command words of a module with subpixel bits
    assert main(["generate", "--header", str(out), "--param", "subpixel_bits=4"]) == 0
    assert out.read_text() == c_header(subpixel_bits=4)
    assert "HSHADE_TRIANGLE_BODY_WORDS" in out.read_text() and "11u" in out.read_text()


@pytest.mark.parametrize("argv,message", [
    (["generate"], "-o FILE (Verilog), --header FILE"),
    (["generate", "--bus", "axi-stream", "--unit", "log2", "-o", "x.v"], "not --unit log2"),
    (["generate", "--header", "x.h", "--param", "normalize=false"], "not normalize"),
    (["generate", "--header", "x.h", "--param", "subpixel_bits=9"], "subpixel_bits"),
])
def test_generate_refuses(argv, message, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not list(tmp_path.iterdir())
