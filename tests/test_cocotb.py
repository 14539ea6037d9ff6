"""The generated Verilog under cocotb 2 and Verilator: a scene's command
stream through the module's ports, every fragment against the model."""

import json
import os
import pathlib

import pytest

from hshade.hdl.shader import COMMAND_LAYOUT, fragment_out_layout
from hshade.model.shader import shade
from hshade.sim.engines.harness import pack
from hshade.sim.render import prepare
from hshade.sim.engines.verilator_shader import TOP, verilog_of
from hshade.sim.flow.verilog import verilator_command

cocotb_tools = pytest.importorskip("cocotb_tools.runner")

BENCH = pathlib.Path(__file__).parent / "cocotb"


def verilator_on_path(tmp_path):
    """cocotb looks for ``verilator`` on PATH: point it at the PyPI package's."""
    cmd, env = verilator_command()
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "verilator").symlink_to(cmd[0])
    return {"PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}",
            "VERILATOR_ROOT": env["VERILATOR_ROOT"],
            # the PyPI build leaves the precompiled-header flag empty
            "MAKEFLAGS": "CFG_CXXFLAGS_PCH_I=-include"}


def test_cocotb_square10(tmp_path, monkeypatch):
    _, _, commands = prepare("square10", "htest")
    model = shade(commands)
    frag_layout = fragment_out_layout(64, 64)
    case = {"commands": [f"{pack(COMMAND_LAYOUT, c):x}" for c in commands],
            "fragments": [f"{pack(frag_layout, f):x}" for f in model.fragments],
            "stall": 0.3, "seed": 5}
    (tmp_path / "case.json").write_text(json.dumps(case))
    source = tmp_path / f"{TOP}.v"
    source.write_text(verilog_of(width=64, height=64))
    for key, value in verilator_on_path(tmp_path).items():
        monkeypatch.setenv(key, value)
    monkeypatch.setenv("HSHADE_COCOTB_CASE", str(tmp_path / "case.json"))
    runner = cocotb_tools.get_runner("verilator")
    runner.build(sources=[source], hdl_toplevel=TOP, build_dir=tmp_path / "build",
                 build_args=["-Wno-fatal", "-Wno-lint", "-Wno-style", "-O2"])
    results = runner.test(hdl_toplevel=TOP, test_module="shader_bench",
                          test_dir=str(BENCH), build_dir=tmp_path / "build",
                          results_xml=str(tmp_path / "results.xml"))
    from cocotb_tools.check_results import get_results
    total, failed = get_results(results)
    assert total == 1 and failed == 0
