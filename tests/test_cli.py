"""The command line: figures, and one-line errors with exit code 2."""

import json
import subprocess
import sys

import pytest


def hshade(*args):
    return subprocess.run([sys.executable, "-m", "hshade", *args], capture_output=True, text=True)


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
