"""render, figure and report from the command line; scene files and their
errors."""

import json
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from hshade.model.scene import load_scene
from hshade.sim.cli import main
from test_cli import assert_refused, forbid, run_cli


def hshade(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "hshade", *args], capture_output=True,
                          text=True, cwd=cwd)


@pytest.mark.parametrize("mode", [pytest.param(mode, marks=pytest.mark.slow)
                                  for mode in ("flat", "gouraud", "htest")] + ["phong"])
def test_sphere_rtl_and_model_pngs_are_identical(mode, tmp_path):
    paths = {}
    for engine in ("model", "rtl"):
        paths[engine] = tmp_path / f"{engine}.png"
        assert main(["render", "--scene", "sphere", "--mode", mode, "--engine", engine,
                     "-o", str(paths[engine])]) == 0
    assert paths["model"].read_bytes() == paths["rtl"].read_bytes()
    with Image.open(paths["rtl"]) as png:
        image = np.asarray(png)
    assert image.shape == (64, 64, 3) and image.max() > 200


@pytest.mark.parametrize("size,tile", [("90x50", "32x48"), ("50x90", "64"), ("40", "16x24")])
def test_a_tiled_render_is_the_whole_frame(size, tile, tmp_path, monkeypatch):
    """``--size WxH`` draws a W x H PNG, and its tiles (``--tile``) the
    same pixels as one viewport (``--tile none``)."""
    monkeypatch.chdir(tmp_path)
    outs = []
    for t in (tile, "none"):
        code, out, err = run_cli("render", "--scene", "torus", "--mode", "htest", "--size", size,
                                 "--tile", t, "-o", f"{t}.png")
        assert (code, err) == (0, ""), err
        outs.append(out)
        with Image.open(f"{t}.png") as png:
            width, height = png.size
        assert f"{width}x{height}" == (size if "x" in size else f"{size}x{size}")
    assert (tmp_path / f"{tile}.png").read_bytes() == (tmp_path / "none.png").read_bytes()
    assert "tiles" in outs[0] and "one viewport" in outs[1]


def test_figure(tmp_path):
    out = tmp_path / "fig1.png"
    assert main(["figure", "-o", str(out)]) == 0
    with Image.open(out) as png:
        width, height = png.size
    assert width > 4 * 256 and height > 256


def test_report_json_square10():
    proc = hshade("report", "--scene", "square10", "--mode", "gouraud", "--engine", "rtl",
                  "--json")
    assert proc.returncode == 0, proc.stderr
    rep = json.loads(proc.stdout)
    assert set(rep) >= {"polygons", "total_cycles", "pixels", "cycles_per_pixel",
                        "phong_polygons", "cycles_per_square"}
    assert len(rep["polygons"]) == 32 and rep["pixels"] == 1600
    assert sum(row["pixels"] for row in rep["polygons"]) == 1600
    assert set(rep["polygons"][0]) == {"id", "triangle", "piece", "mode", "pixels",
                                       "setup_cycles", "cycles"}
    # one 64 x 64 tile: every triangle sent once, the read-out a word a cycle or slower
    assert (rep["tiles"], rep["triangles"], rep["triangles_sent"]) == (1, 32, 32)
    assert rep["readout_cycles"] >= 64 * 64
    assert rep["frame_cycles"] >= rep["total_cycles"] + 64 * 64 - 1
    assert rep["frames_per_s"] == pytest.approx(rep["clock_mhz"] * 1e6 / rep["frame_cycles"])


TOML = """
primitive = "torus"
size = 32
[camera]
azimuth = 10
[material]
shininess = 64
threshold = 0.9
"""


def test_toml_scene(tmp_path):
    path = tmp_path / "torus.toml"
    path.write_text(TOML)
    scene = load_scene(str(path))
    assert scene.size == 32 and scene.lighting.shininess == 64 and len(scene.geometry) > 50
    out = tmp_path / "torus.png"
    assert main(["render", "--scene", str(path), "--mode", "htest", "-o", str(out)]) == 0


def test_mesh_file_scene(tmp_path):
    import trimesh
    trimesh.creation.icosphere(subdivisions=1).export(tmp_path / "ball.stl")
    (tmp_path / "ball.json").write_text(json.dumps({"mesh": "ball.stl", "size": 32}))
    scene = load_scene(str(tmp_path / "ball.json"))
    assert len(scene.geometry) > 20


@pytest.mark.parametrize("content,message", [
    ("{bad", "not valid JSON"),
    ('{"primitive": "sphere", "material": {"shininess": 300}}',
     "material.shininess must be an integer from 1 to 128, not 300"),
    ('{"mesh": "missing.obj"}', "mesh file not found: missing.obj"),
    ('{"primitive": "teapot"}', "primitive must be one of"),
    ('{"primitive": "sphere", "mesh": "x.obj"}', "give exactly one"),
    ('{"primitive": "sphere", "light": {"direction": [0, 0, 0]}}', "must not be the zero vector"),
    ('{"primitive": "sphere", "colour": 1}', "colour is not a known field"),
    ('{"primitive": "sphere", "size": 4096}', "size must be an integer from 1 to 2048"),
    ('{"primitive": "sphere", "size": [640, 0]}', "or a pair [width, height] of them, not [640, 0]"),
    ('{"mesh": "junk.obj"}', "has no triangles"),
])
def test_bad_scene_files(content, message, tmp_path):
    (tmp_path / "junk.obj").write_text("this is not a mesh\n")
    path = tmp_path / "scene.json"
    path.write_text(content)
    proc = hshade("render", "--scene", str(path), "--mode", "flat", "-o", "x.png", cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert message in proc.stderr


@pytest.mark.parametrize("args,message", [
    (["render", "--scene", "sphere", "--mode", "shiny", "-o", "x.png"], "invalid choice: 'shiny'"),
    (["render", "--scene", "nope", "--mode", "flat", "-o", "x.png"], "unknown scene 'nope'"),
    (["render", "--scene", "sphere", "--mode", "flat", "-o", "x.png", "--size", "4096"],
     "--size 4096 is outside 1..2048"),
    (["render", "--scene", "sphere", "--mode", "flat", "-o", "x.png", "--size", "640x2049"],
     "--size 640x2049 is outside 1..2048"),
    (["render", "--scene", "sphere", "--mode", "flat", "-o", "x.png", "--tile", "2048"],
     "--tile 2048 is outside 1..1024"),
    (["render", "--scene", "missing.toml", "--mode", "flat", "-o", "x.png"],
     "cannot read scene file missing.toml"),
    (["render", "--scene", "sphere", "--mode", "flat", "-o", "/nonexistent/x.png"],
     "cannot write /nonexistent/x.png"),
    (["generate", "-o", "x.v", "--param", "width=4096"], "width must be from 1 to 2048, not 4096"),
])
def test_bad_arguments(args, message, tmp_path):
    proc = hshade(*args, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert message in proc.stderr


DEEP = 5000


@pytest.mark.parametrize("name,text", [
    ("deep.json", '{"primitive": "cube", "camera": ' + "[" * DEEP + "]" * DEEP + "}"),
    ("deep.toml", 'primitive = "cube"\ncamera = ' + "[" * DEEP + "]" * DEEP + "\n"),
    ("deeper.json", "[" * 100_000 + "]" * 100_000),
])
@pytest.mark.parametrize("command", [["render", "-o", "x.png"], ["report"]])
def test_deeply_nested_scene_files(name, text, command, tmp_path, monkeypatch):
    """Both readers recurse once per level: past Python's limit it is one
    line naming the file, not a RecursionError."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / name).write_text(text)
    assert_refused(run_cli(*command, "--scene", name, "--mode", "flat"),
                   f"{name}: nested too deeply")
    assert not (tmp_path / "x.png").exists()


@pytest.mark.parametrize("scene,words", [
    ({"primitive": ["sphere"]}, ["primitive must be one of", "not ['sphere']"]),
    ({"primitive": {"name": "sphere"}}, ["primitive must be one of", "not {'name': 'sphere'}"]),
    ({"primitive": "cube", "light": {"direction": [1e-200, 1e-200, 0]}},
     ["light.direction is too short to normalize", "1e-200"]),
    ({"primitive": "cube", "light": {"direction": [0, 0, -2]}},
     ["light.direction must not point straight away from the viewer"]),
    ({"primitive": "cube", "camera": {"fill": float("nan")}}, ["camera.fill", "not nan"]),
    ({"primitive": "cube", "camera": {"azimuth": float("inf")}}, ["camera.azimuth", "not inf"]),
    ({"primitive": "cube", "size": 16.0}, ["size must be an integer", "not 16.0"]),
    ({"primitive": "cube", "light": ["x" * 1000]}, ["light must be a table", "..."]),
    ([1, 2], ["the top level must be a table"]),
    ({"primitive": "cube", "bad\nkey": 1}, ["'bad\\nkey' is not a known field"]),
    ({"mesh": "same.obj"}, ["mesh same.obj has all its vertices at one point"]),
    ({"mesh": "huge.obj"}, ["mesh huge.obj has a coordinate of 1e+300"]),
    ({"mesh": "tiny.obj"}, ["mesh tiny.obj"]),
    ({"mesh": "far.obj"}, ["mesh far.obj is too small for its distance from the origin"]),
    ({"mesh": "nan.obj"}, ["mesh"]),
    ({"mesh": 7}, ["mesh must be a path, not 7"]),
])
def test_bad_values_in_scene_files(scene, words, tmp_path, monkeypatch):
    """One line naming the file, the field and the value, and no numpy
    warning on the way (run_cli makes one an error)."""
    monkeypatch.chdir(tmp_path)
    meshes = {"same": [(1, 1, 1)] * 3, "huge": [(1e300, 0, 0), (0, 1e300, 0), (0, 0, 1e300)],
              "tiny": [(1e-300, 0, 0), (0, 1e-300, 0), (0, 0, 1e-300)],
              "far": [(1e9, 0, 0), (1e9, 1e-1, 0), (1e9, 0, 1e-1)],
              "nan": [(float("nan"), 0, 0), (0, 1, 0), (0, 0, 1)]}
    for name, vertices in meshes.items():
        lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in vertices] + ["f 1 2 3"]
        (tmp_path / f"{name}.obj").write_text("\n".join(lines) + "\n")
    (tmp_path / "scene.json").write_text(json.dumps(scene))
    assert_refused(run_cli("render", "--scene", "scene.json", "--mode", "phong", "-o", "x.png"),
                   "scene.json: ", *words)
    assert not (tmp_path / "x.png").exists()


def test_the_file_size_is_checked_even_with_size_given(tmp_path):
    path = tmp_path / "scene.json"
    path.write_text('{"primitive": "cube", "size": 0}')
    assert_refused(run_cli("render", "--scene", path, "--mode", "flat", "--size", "16",
                           "-o", tmp_path / "x.png"), "size must be an integer from 1")


@pytest.mark.parametrize("args,words", [
    (["--scale", "0"], ["--scale", "not 0"]),
    (["--scale", "-3"], ["--scale", "not -3"]),
    (["--scale", "9"], ["--scale", "not 9"]),
    (["--size", "0"], ["--size 0"]),
    (["--size", "640x"], ["--size must be N or WxH", "'640x'"]),
    (["--tile", "0x64"], ["--tile 0x64", "1..1024"]),
    (["--tile", "big"], ["--tile must be TWxTH, N or none", "'big'"]),
    (["--tile", "none", "--engine", "rtl"], ["--tile none", "--engine model, not rtl"]),
    (["--tile", "none", "--engine", "verilator"], ["--tile none", "not verilator"]),
    (["--vcd", "x.vcd"], ["--vcd needs --engine rtl", "not model"]),
    (["--vcd", "x.vcd", "--engine", "verilator"], ["--vcd needs --engine rtl", "not verilator"]),
    (["--vcd", "/nonexistent/x.vcd", "--engine", "rtl"],
     ["cannot write /nonexistent/x.vcd (--vcd): no folder /nonexistent"]),
    (["--vcd", ".", "--engine", "rtl"], ["cannot write . (--vcd): it is a folder"]),
    (["-o", "."], ["cannot write . (-o): it is a folder"]),
    (["-o", "/nonexistent/y.png"], ["cannot write /nonexistent/y.png (-o)"]),
])
def test_render_refuses_before_work(args, words, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    forbid(monkeypatch, "hshade.sim.render.run_frame")
    argv = ["render", "--scene", "cube", "--mode", "flat", "-o", "x.png", *args]
    assert_refused(run_cli(*argv), *words)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args,words", [
    (["--clock", "nan"], ["--clock", "not nan"]),
    (["--clock", "-1"], ["--clock", "not -1"]),
    (["--clock", "0"], ["--clock", "not 0"]),
    (["--clock", "inf"], ["--clock", "not inf"]),
    (["--size", "8x0"], ["--size 8x0"]),
    (["--size", "3000"], ["--size 3000"]),
    (["--tile", "none"], ["--tile none", "not rtl"]),
    (["--tile", "64x1025"], ["--tile 64x1025"]),
])
def test_report_refuses_before_work(args, words, monkeypatch):
    forbid(monkeypatch, "hshade.sim.render.report")
    assert_refused(run_cli("report", "--scene", "cube", "--mode", "flat", "--json", *args),
                   *words)


@pytest.mark.parametrize("clock", [float("nan"), float("inf"), -1.0, 0])
def test_report_checks_its_clock(clock, monkeypatch):
    from hshade.sim.render import report
    forbid(monkeypatch, "hshade.sim.render.prepare")
    with pytest.raises(ValueError, match="clock_mhz must be a positive finite number"):
        report("cube", "flat", "rtl", clock_mhz=clock)


def test_figure_refuses_before_work(monkeypatch):
    forbid(monkeypatch, "hshade.sim.render.run_frame")
    assert_refused(run_cli("figure", "--size", "4096", "-o", "fig.png"), "--size 4096")
    assert_refused(run_cli("figure", "-o", "/nonexistent/fig.png"), "(-o)")


def test_an_empty_view_renders_black(tmp_path):
    """A mesh seen only from behind is culled whole: a black frame, not an
    error (the file is good; nothing faces the camera)."""
    (tmp_path / "back.obj").write_text("v 1 0 0\nv 0 1 0\nv 0 0 1\nf 3 2 1\n")
    (tmp_path / "back.json").write_text('{"mesh": "back.obj", "size": 16}')
    code, out, err = run_cli("render", "--scene", tmp_path / "back.json", "--mode", "phong",
                             "-o", tmp_path / "x.png")
    assert (code, err) == (0, "") and "0 fragments" in out
    with Image.open(tmp_path / "x.png") as png:
        assert np.asarray(png).max() == 0
