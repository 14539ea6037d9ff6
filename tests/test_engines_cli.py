"""render, figure and report on every built-in scene with every engine.

Each command must end with exit code 0, and the engines must draw the same
image. The Verilator engine runs every scene and mode in CI (a run is about
a second once the build is cached); the Amaranth simulator, some ten
seconds a run, takes the small scenes at 16 x 16 in CI and the rest under
``slow``.
"""

import json

import pytest

from hshade.model.scene import BUILTIN_SCENES
from hshade.sim.cli import main
from hshade.sim.render import MODES


SCENES = list(BUILTIN_SCENES)
SMALL_SCENES = ["square10", "fill", "cube"]


def _rtl_cases(small, slow):
    """(scene, size) pairs for the Amaranth simulator: the small scenes at
    16 x 16 in CI, every scene at the default size under ``slow``."""
    fast = [pytest.param(s, 16, id=f"{s}-16") for s in SMALL_SCENES]
    heavy = [pytest.param(s, None, id=f"{s}-64", marks=pytest.mark.slow) for s in SCENES]
    return (fast if small else []) + (heavy if slow else [])


def _size_args(size):
    return [] if size is None else ["--size", str(size)]


def _render(tmp_path, scene, mode, engine, size=None):
    out = tmp_path / f"{scene}_{mode}_{engine}.png"
    assert main(["render", "--scene", scene, "--mode", mode, "--engine", engine,
                 "-o", str(out), *_size_args(size)]) == 0
    return out.read_bytes()


@pytest.mark.parametrize("mode", list(MODES))
@pytest.mark.parametrize("scene", SCENES)
def test_render_verilator_equals_model(scene, mode, tmp_path, capsys):
    """Every scene in every mode: the Verilator engine's PNG is the model's,
    and its summary line counts the polygons the module shaded Phong (also
    those without a fragment, which the engine cannot see)."""
    assert _render(tmp_path, scene, mode, "verilator") == _render(tmp_path, scene, mode, "model")
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2 and lines[0].split(";")[1] == lines[1].split(";")[1]


@pytest.mark.parametrize("scene, size", _rtl_cases(small=True, slow=True))
def test_render_rtl_equals_model(scene, size, tmp_path):
    assert (_render(tmp_path, scene, "htest", "rtl", size)
            == _render(tmp_path, scene, "htest", "model", size))


@pytest.mark.parametrize("scene", SCENES)
@pytest.mark.parametrize("engine", ["model", "verilator"])
def test_figure(scene, engine, tmp_path):
    out = tmp_path / "fig.png"
    assert main(["figure", "--scene", scene, "--engine", engine, "-o", str(out)]) == 0
    assert out.stat().st_size > 0


@pytest.mark.parametrize("scene, size", _rtl_cases(small=False, slow=True)
                         + [pytest.param("cube", 16, id="cube-16")])
def test_figure_rtl(scene, size, tmp_path):
    out = tmp_path / "fig.png"
    assert main(["figure", "--scene", scene, "--engine", "rtl", "-o", str(out),
                 *_size_args(size)]) == 0


def _report(scene, mode, engine, capsys, size=None):
    assert main(["report", "--scene", scene, "--mode", mode, "--engine", engine, "--json",
                 *_size_args(size)]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("mode", list(MODES))
@pytest.mark.parametrize("scene", SCENES)
def test_report_verilator(scene, mode, capsys):
    """``report`` checks the engine's fragments against the model's itself;
    here every polygon's pixels add up to the frame's."""
    rep = _report(scene, mode, "verilator", capsys)
    assert sum(row["pixels"] for row in rep["polygons"]) == rep["pixels"] > 0
    assert rep["phong_polygons"] == rep["status"]["phong_polygons"]


@pytest.mark.parametrize("scene, size", _rtl_cases(small=True, slow=True))
def test_report_rtl_equals_verilator(scene, size, capsys):
    """The two cycle-accurate engines count the same cycles."""
    rtl = _report(scene, "htest", "rtl", capsys, size)
    verilated = _report(scene, "htest", "verilator", capsys, size)
    assert rtl["total_cycles"] == verilated["total_cycles"]
    assert [r["cycles"] for r in rtl["polygons"]] == [r["cycles"] for r in verilated["polygons"]]


@pytest.mark.parametrize("scene, size, tile", [("sphere", "100x70", "32x32"),
                                               ("fill", "70x130", "64x64"),
                                               ("square10", "150x100", "64x64")])
def test_tiled_verilator_equals_the_whole_frame(scene, size, tile, tmp_path):
    """A frame of many tiles through the Verilator engine: the model's
    frame drawn in one viewport, pixel for pixel. (Two tile sizes, the
    module's and the report's below: a Verilator build each, cached.)"""
    out = {}
    for engine, t in (("verilator", tile), ("model", "none")):
        out[engine] = tmp_path / f"{engine}.png"
        assert main(["render", "--scene", scene, "--mode", "htest", "--engine", engine,
                     "--size", size, "--tile", t, "-o", str(out[engine])]) == 0
    assert out["verilator"].read_bytes() == out["model"].read_bytes()


def test_tiled_rtl_equals_the_whole_frame(tmp_path):
    out = {}
    for engine, t in (("rtl", "16x16"), ("model", "none")):
        out[engine] = tmp_path / f"{engine}.png"
        assert main(["render", "--scene", "fill", "--mode", "phong", "--engine", engine,
                     "--size", "24x20", "--tile", t, "-o", str(out[engine])]) == 0
    assert out["rtl"].read_bytes() == out["model"].read_bytes()


def test_tiled_report(capsys):
    """``report`` checks the tiled frame against the model's tiled stream
    itself; here its tiles, triangles and cycles add up."""
    assert main(["report", "--scene", "sphere", "--mode", "phong", "--engine", "verilator",
                 "--size", "100x70", "--tile", "32x32", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert (rep["width"], rep["height"], rep["tile"], rep["tiles"]) == (100, 70, [32, 32], 12)
    assert rep["triangles_sent"] == len(rep["polygons"]) > rep["triangles"] > 0
    assert rep["readout_cycles"] >= 12 * 32 * 32
    assert rep["frame_cycles"] > rep["total_cycles"]
    assert rep["frames_per_s"] == pytest.approx(rep["clock_mhz"] * 1e6 / rep["frame_cycles"])
    assert {row["triangle"] for row in rep["polygons"]} <= set(range(rep["triangles"]))


def test_tiled_report_text(capsys):
    """The table shows "-" for a polygon whose mode the engine cannot see
    (sent to a tile where it draws nothing)."""
    assert main(["report", "--scene", "sphere", "--mode", "phong", "--engine", "verilator",
                 "--size", "100x70", "--tile", "32x32"]) == 0
    out = capsys.readouterr().out
    assert "tiles             12 of 32x32" in out and "frames/s" in out


def test_tiles_cost(capsys):
    """``hshade tiles``: a frame in tiles against one untiled module, the
    same fragments, the extra cycles and the read-out's share as measured."""
    assert main(["tiles", "--scene", "sphere", "--mode", "gouraud", "--size", "24x20",
                 "--tile", "8x8", "--tile", "24x10", "--engine", "rtl", "--json"]) == 0
    cost = json.loads(capsys.readouterr().out)
    whole, tiled = cost["untiled"], cost["tiled"]
    assert whole["tiles"] == 1 and [t["tiles"] for t in tiled] == [9, 2]
    assert whole["readout_cycles"] == 24 * 20 and tiled[0]["readout_cycles"] == 9 * 64
    for row in tiled:
        assert row["pixels"] == whole["pixels"] > 0
        assert row["triangles_sent"] >= whole["triangles_sent"]
        assert row["extra"] == pytest.approx(row["frame_cycles"] / whole["frame_cycles"] - 1)
    # the untiled module is sent the triangles that reach the frame
    assert 0 < whole["triangles_sent"] <= whole["triangles"]
    assert main(["tiles", "--scene", "sphere", "--mode", "gouraud", "--size", "24x20",
                 "--tile", "8x8", "--engine", "rtl"]) == 0
    assert "vs untiled" in capsys.readouterr().out


def test_tiles_cost_errors(capsys):
    assert main(["tiles", "--scene", "sphere", "--mode", "phong", "--tile", "0x8"]) == 2
    err = capsys.readouterr().err
    assert "--tile" in err and "0x8" in err and len(err.strip().splitlines()) == 1
