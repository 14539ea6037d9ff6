"""The command line: figures, and one-line errors with exit code 2.

The rule for every command: a bad value, file, path or parameter ends with
one line on stderr naming the flag or file and the value, and exit code 2,
before any work or output; anything else (a bug) keeps its traceback.
:func:`run_cli` and :func:`assert_refused` check it in this process (the
fuzz tests and the render tests use them too).
"""

import contextlib
import io
import json
import subprocess
import sys
import warnings

import pytest

from hshade.sim.cli import main


def hshade(*args):
    return subprocess.run([sys.executable, "-m", "hshade", *args], capture_output=True, text=True)


def run_cli(*args):
    """``hshade ARGS`` in this process: (exit code, stdout, stderr). A
    warning (numpy's among them) raises, so it fails the test."""
    out, err = io.StringIO(), io.StringIO()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main([str(a) for a in args])
    return code, out.getvalue(), err.getvalue()


def assert_refused(result, *words):
    """Exit code 2, nothing on stdout, and one line on stderr holding each
    of ``words`` (the flag or file, and the value)."""
    code, out, err = result
    assert code == 2, err
    assert out == "" and err.count("\n") == 1 and err.startswith("hshade: error: "), err
    for word in words:
        assert word in err, err


def forbid(monkeypatch, target):
    """Make ``target`` (the command's work) fail the test if it is called:
    a refusal must come before it."""
    def called(*args, **kwargs):
        raise AssertionError(f"{target} ran before the arguments were refused")
    monkeypatch.setattr(target, called)


@pytest.mark.parametrize("args,message", [
    (["generate", "--unit", "log2", "-o", "x.v", "--param", "table_size=48"],
     "table_size must be a power of two, not 48"),
    (["generate", "--unit", "log2", "-o", "x.v", "--param", "width=0"],
     "width must be from 2 to 32, not 0"),
    (["generate", "--unit", "power", "-o", "x.v", "--param", "max_exponent=0"],
     "max_exponent must be from 1 to 1023, not 0"),
    (["generate", "--unit", "power", "-o", "x.v", "--param", "width=8"],
     "unit 'power' has no parameter 'width'"),
    (["generate", "--unit", "power", "-o", "x.v", "--param", "width"],
     "--param wants key=value, not 'width'"),
    (["generate", "--unit", "nope", "-o", "x.v"], "invalid choice: 'nope'"),
    (["generate", "--unit", "log2", "-o", "/nonexistent/dir/x.v"], "cannot write"),
    (["frobnicate"], "invalid choice"),
    (["synth", "--unit", "log2", "--timeout", "-1"], "--timeout must be 0 or more minutes, not -1"),
])
def test_errors_are_one_line_exit_2(args, message, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "hshade", *args], capture_output=True,
                          text=True, cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert message in proc.stderr


def test_accuracy_json():
    proc = hshade("accuracy", "--json")
    assert proc.returncode == 0, proc.stderr
    figures = json.loads(proc.stdout)
    for key in ("log2", "exp2", "divider", "power"):
        assert set(figures[key]) >= {"max_abs_err", "max_rel_err", "samples"}
        assert figures[key]["samples"] > 0
    assert set(figures["mitchell"]) == {"divider", "power"}
    assert figures["divider"]["max_rel_err"] <= 2 ** -11
    assert figures["power"]["max_abs_err"] <= 1 / 256
    assert figures["divider"]["samples"] >= 10 ** 6
    assert figures["light"]["max_abs_err"] <= 2 and figures["light"]["samples"] >= 10_000


def test_accuracy_table():
    proc = hshade("accuracy")
    assert proc.returncode == 0, proc.stderr
    assert "mitchell divider" in proc.stdout


@pytest.mark.parametrize("args,words", [
    (["bench", "sim", "--size", "0"], ["--size 0"]),
    (["bench", "sim", "--size", "4096"], ["--size 4096", "1..2048"]),
    (["bench", "sim", "--size", "64x4096"], ["--size 64x4096"]),
    (["bench", "sim", "--size", "64by64"], ["--size must be N or WxH", "'64by64'"]),
    (["bench", "sim", "--runs", "0"], ["--runs", "not 0"]),
])
def test_bench_refuses_before_work(args, words, monkeypatch):
    forbid(monkeypatch, "hshade.sim.studies.bench.bench_sim")
    assert_refused(run_cli(*args), *words)


@pytest.mark.parametrize("args,words", [
    (["--size", "0"], ["--size 0"]),
    (["--size", "-64"], ["--size -64"]),
    (["--size", "64x48"], ["--size 64x48", "give --size N"]),
    (["--plot", "/nonexistent/plot.png"], ["cannot write /nonexistent/plot.png", "--plot"]),
])
def test_quality_refuses_before_work(args, words, monkeypatch):
    forbid(monkeypatch, "hshade.model.quality.quality_report")
    assert_refused(run_cli("quality", *args), *words)


@pytest.mark.parametrize("args,words", [
    (["--freq", "nan"], ["--freq", "not nan"]),
    (["--freq", "-5"], ["--freq", "not -5"]),
    (["--freq", "0"], ["--freq", "not 0"]),
    (["--freq", "1e309"], ["--freq", "not inf"]),
    (["--freq", "abc"], ["--freq", "'abc'"]),
    (["--seed", "-1"], ["--seed", "not -1"]),
    (["--timeout", "inf"], ["--timeout", "not inf"]),
    (["--timeout", "nan"], ["--timeout", "not nan"]),
    (["--lut-mul-width", "65"], ["--lut-mul-width", "not 65"]),
    (["--device", "ice40-up5k", "--dsp-registers", "all"], ["--dsp-registers", "ice40-up5k"]),
    (["--keep", __file__], ["--keep", "must name a folder"]),
    (["--param", "width=0"], ["width must be from 2 to 32, not 0"]),
])
def test_synth_refuses_before_work(args, words, monkeypatch):
    monkeypatch.setattr("hshade.sim.flow.synth.check_tools", lambda device: None)
    forbid(monkeypatch, "hshade.sim.flow.synth.synthesize")
    assert_refused(run_cli("synth", "--unit", "log2", *args), *words)


def test_synth_takes_good_values(monkeypatch, capsys):
    """The checks pass what is good: the values reach :func:`synthesize`
    (the default DSP registers too)."""
    seen = {}
    def synthesize(unit, **kwargs):
        seen.update(kwargs)
        return {"device": kwargs["device"], "fmax_mhz": 1.0, "lut4": 1, "ff": 1, "dsp": 0,
                "bram": 0, "lut_multipliers": 0}
    monkeypatch.setattr("hshade.sim.flow.synth.check_tools", lambda device: None)
    monkeypatch.setattr("hshade.sim.flow.units.build_unit", lambda name, params: name)
    monkeypatch.setattr("hshade.sim.flow.synth.synthesize", synthesize)
    assert main(["synth", "--unit", "log2", "--freq", "62.5", "--seed", "7", "--json"]) == 0
    assert seen["freq_mhz"] == 62.5 and seen["seed"] == 7 and seen["dsp_registers"] == "input"
    assert json.loads(capsys.readouterr().out)["unit"] == "log2"


@pytest.mark.parametrize("name", ["bad name", "bad-name", "9lives", "$top", "module", "wire", ""])
def test_generate_refuses_a_name_that_is_not_an_identifier(name, tmp_path, monkeypatch):
    forbid(monkeypatch, "hshade.sim.flow.verilog.to_verilog")
    out = tmp_path / "x.v"
    assert_refused(run_cli("generate", "--unit", "log2", "-o", out, "--name", name),
                   "--name", repr(name))
    assert not out.exists()


def test_generate_refuses_a_missing_folder_before_work(monkeypatch):
    forbid(monkeypatch, "hshade.sim.flow.verilog.to_verilog")
    assert_refused(run_cli("generate", "--unit", "log2", "-o", "/nonexistent/x.v"),
                   "cannot write /nonexistent/x.v", "-o")


def test_a_parameter_error_is_a_user_error():
    from hshade.sim.flow.units import ParameterError, build_unit, parse_params
    with pytest.raises(ParameterError, match="width must be from 2 to 32, not 0"):
        build_unit("log2", {"width": 0})
    with pytest.raises(ParameterError, match="must be an integer, not 'wide'"):
        build_unit("log2", parse_params(["width=wide"]))
    with pytest.raises(ParameterError, match="has no parameter 'colour'"):
        build_unit("log2", {"colour": 1})
    with pytest.raises(ParameterError, match="unknown unit 'nope'"):
        build_unit("nope")


def test_a_configuration_parameter_error_is_a_user_error():
    """:func:`construct` does for a configuration (``accuracy --raster
    --param``) what :func:`build_unit` does for a unit."""
    from hshade.formats import RasterConfig
    from hshade.sim.flow.units import ParameterError, construct
    with pytest.raises(ParameterError, match=r"table_size must be a power of two, not 3 "
                                             r"\(unit raster with table_size=3\)"):
        construct(RasterConfig, {"table_size": 3}, what="raster")
    with pytest.raises(ParameterError, match="unit 'raster' has no parameter 'bogus'"):
        construct(RasterConfig, {"bogus": 1}, what="raster")
    assert construct(RasterConfig, {"table_size": 64}, what="raster").table_size == 64


@pytest.mark.parametrize("error", [ValueError, TypeError, KeyError])
def test_a_bug_is_not_a_user_error(error, monkeypatch, tmp_path):
    """A ``ValueError`` or ``TypeError`` that is not one of the user errors
    is a bug: it leaves :func:`main` with its traceback, not as one line."""
    def broken(*args, **kwargs):
        raise error("a bug")
    monkeypatch.setattr("hshade.sim.flow.units.build_unit", broken)
    with pytest.raises(error, match="a bug"):
        main(["generate", "--unit", "log2", "-o", str(tmp_path / "x.v")])


def test_a_floating_point_fault_is_a_bug_not_a_warning(monkeypatch, tmp_path):
    """A NaN made after the checks is raised where it is made (a bug, with
    its traceback), not warned about on stderr and carried on."""
    import numpy as np
    def nan_frame(*args, **kwargs):
        return np.zeros(3) / np.zeros(3)
    monkeypatch.setattr("hshade.sim.render.run_frame", nan_frame)
    with pytest.raises(FloatingPointError):
        main(["render", "--scene", "fill", "--mode", "flat", "-o", str(tmp_path / "x.png")])


def test_a_bug_exits_1_with_its_traceback(tmp_path):
    code = ("import sys, hshade.sim.render as r\n"
            "def broken(*a, **k): raise ValueError('a bug')\n"
            "r.run_frame = broken\n"
            "from hshade.sim.cli import main\n"
            "sys.exit(main(['render', '--scene', 'fill', '--mode', 'flat', '-o', 'x.png']))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=tmp_path)
    assert proc.returncode == 1
    assert "Traceback" in proc.stderr and "ValueError: a bug" in proc.stderr


@pytest.mark.parametrize("args, words", [
    (["--param", "table_size=3"], ["table_size must be a power of two, not 3"]),
    (["--param", "bogus=3"], ["has no parameter 'bogus'"]),
    (["--count", "-1"], ["--count", "-1"]),
])
def test_accuracy_raster_refuses_before_work(args, words, monkeypatch):
    forbid(monkeypatch, "hshade.model.raster.raster_error_figures")
    assert_refused(run_cli("accuracy", "--raster", *args), *words)
