"""``hshade board build`` and ``board sim`` on the command line: what a user
can get wrong is refused in one line with exit code 2, before any work;
``board sim`` writes the decoded screen (slow: a minute)."""

import json

import pytest
from PIL import Image

from hshade.sim.cli import main


@pytest.mark.parametrize("argv, message", [
    (["--board", "ulx3s-45f"], "--board ulx3s-45f: its 108 block RAMs cannot hold"),
    (["--board", "ulx3s-12f"], "--board ulx3s-12f: its 56 block RAMs cannot hold"),
    (["--board", "nexys"], "--board must be one of"),
    (["--seeds", "1,x"], "--seeds wants distinct non-negative integers"),
    (["--seeds", "2,2"], "--seeds wants distinct non-negative integers"),
    (["--folder", "/"], "--folder must be under the working directory"),
    (["-o", "/no/such/folder/hshade.bit"], "cannot write /no/such/folder/hshade.bit (-o)"),
])
def test_build_refuses_in_one_line(argv, message, capsys):
    assert main(["board", "build", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("argv, message", [
    (["--scene", "nosuch", "--mode", "phong"], "nosuch"),
    (["--scene", "sphere", "--mode", "phong", "--spin", "nan"], "--spin must be a finite"),
    (["--scene", "sphere", "--mode", "phong", "-o", "/no/such/x.png"], "cannot write"),
])
def test_sim_refuses_in_one_line(argv, message, capsys):
    assert main(["board", "sim", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


@pytest.mark.slow
def test_sim_writes_the_screen(tmp_path, capsys):
    png = tmp_path / "screen.png"
    assert main(["board", "sim", "--scene", "sphere", "--mode", "flat", "-o", str(png),
                 "--json"]) == 0
    row = json.loads(capsys.readouterr().out)
    assert row["mismatches"] == 0 and row["timing"]["h_total"] == 800
    assert row["status"]["frames"] == 1
    with Image.open(png) as image:
        assert image.size == (640, 480)
