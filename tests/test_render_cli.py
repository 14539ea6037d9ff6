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


def hshade(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "hshade", *args], capture_output=True,
                          text=True, cwd=cwd)


@pytest.mark.parametrize("mode", ["flat", "gouraud", "phong", "htest"])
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
    assert set(rep["polygons"][0]) == {"id", "mode", "pixels", "setup_cycles", "cycles"}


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
    ('{"primitive": "sphere", "size": 4096}', "size must be an integer from 16 to 1024"),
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
    (["render", "--scene", "sphere", "--mode", "flat", "-o", "x.png", "--size", "2048"],
     "size 2048 is outside 16..1024"),
    (["render", "--scene", "missing.toml", "--mode", "flat", "-o", "x.png"],
     "cannot read scene file missing.toml"),
    (["render", "--scene", "sphere", "--mode", "flat", "-o", "/nonexistent/x.png"],
     "cannot write /nonexistent/x.png"),
    (["generate", "-o", "x.v", "--param", "width=2048"], "width must be from 1 to 1024, not 2048"),
])
def test_bad_arguments(args, message, tmp_path):
    proc = hshade(*args, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert message in proc.stderr
