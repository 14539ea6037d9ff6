"""The library API as a user driving it from Python finds it: scenes given
as objects, the light set-up's automatic threshold, the model's viewport
taken from the scene, ``hshade bench model``, and docs/api.md's example run
as it is written."""

import json
import os
import pathlib
import re

import numpy as np
import pytest

from hshade.model.host import quantize
from hshade.model.light import LightSetup
from hshade.model.scene import (Lighting, SceneError, auto_threshold, builtin_scene,
                                get_scene, load_scene, mesh_scene)
from hshade.model.shader import shade, shade_geometry
from hshade.formats import ShaderConfig
from hshade.sim.render import MODES, prepare, run_frame, threshold_of

from test_cli import assert_refused, forbid, run_cli


DOCS = pathlib.Path(__file__).resolve().parent.parent / "docs"


def test_prepare_and_run_frame_take_a_scene():
    scene = builtin_scene("torus", 48)
    by_name, setup, commands = prepare("torus", "htest", 48)
    same, setup2, commands2 = prepare(scene, "htest")
    assert same is scene and setup2 == setup and commands2 == commands
    for engine_frame in (run_frame(scene, "htest", "model"),
                         run_frame(scene, "htest", "model", size=48)):
        want = run_frame("torus", "htest", "model", size=48)
        np.testing.assert_equal(engine_frame.rgb, want.rgb)
        assert engine_frame.fragments == want.fragments and engine_frame.phong == want.phong
    with pytest.raises(ValueError, match="built for 48 x 48, not size 64"):
        prepare(scene, "flat", 64)
    with pytest.raises(TypeError, match="a name, a path or a Scene"):
        prepare(42, "flat")


def test_a_scene_file_as_a_path_object(tmp_path):
    path = tmp_path / "ball.toml"
    path.write_text('primitive = "sphere"\nsize = 32\n')
    assert get_scene(path).size == 32
    frame = run_frame(path, "phong", "model")
    assert frame.rgb.shape == (32, 32, 3) and frame.rgb.max() > 100


def test_from_lighting_without_a_threshold_derives_it():
    lighting = Lighting(shininess=16)
    assert lighting.threshold is None
    assert LightSetup.from_lighting(lighting) == LightSetup.from_lighting(
        lighting, threshold=auto_threshold(lighting))
    given = Lighting(threshold=0.75)
    assert LightSetup.from_lighting(given) == LightSetup.from_lighting(Lighting(), threshold=0.75)
    assert LightSetup.from_lighting(given, threshold=0.5).threshold != \
        LightSetup.from_lighting(given).threshold


def test_shade_takes_the_viewport_of_a_scene():
    scene, _, commands = prepare("sphere", "phong", 128)
    run = shade(commands, scene)
    assert run.buffers.depth.shape == (128, 128)
    assert run.fragments == shade(commands, ShaderConfig(width=128, height=128)).fragments
    assert ShaderConfig.of(scene) == ShaderConfig(width=128, height=128)
    # without one, the module's default viewport: a quarter of the sphere
    small = shade(commands)
    assert small.buffers.depth.shape == (64, 64)
    assert 0 < len(small.fragments) < len(run.fragments) / 2
    frame = run_frame(scene, "phong", "model")
    assert len(frame.fragments) == len(run.fragments)
    with pytest.raises(TypeError, match="ShaderConfig or a Scene"):
        shade(commands, 128)


def test_mesh_scene():
    import trimesh
    mesh = trimesh.creation.icosphere(subdivisions=1)
    scene = mesh_scene(mesh, 40, name="ball")
    assert (scene.name, scene.size) == ("ball", 40) and 0 < len(scene.geometry) < 80
    with pytest.raises(SceneError, match="size 0 is outside"):
        mesh_scene(mesh, 0)
    with pytest.raises(SceneError, match="size 640 x 4096 is outside"):
        mesh_scene(mesh, (640, 4096))
    flat = trimesh.Trimesh(vertices=np.zeros((3, 3)), faces=[[0, 1, 2]], process=False)
    with pytest.raises(SceneError, match="all its vertices at one point"):
        mesh_scene(flat, 40)


def test_sphere_subdivisions_in_a_scene_file(tmp_path):
    path = tmp_path / "dense.toml"
    path.write_text('primitive = "sphere"\nsubdivisions = 4\n')
    assert len(load_scene(str(path)).geometry) == 20 * 4 ** 4 // 2
    for text, words in [('primitive = "cube"\nsubdivisions = 3\n', "goes with primitive"),
                        ('primitive = "sphere"\nsubdivisions = 7\n', "from 0 to 6, not 7"),
                        ('primitive = "sphere"\nsubdivisions = true\n', "not True")]:
        path.write_text(text)
        with pytest.raises(SceneError, match=re.escape(words)):
            load_scene(str(path))


def test_bench_model_json():
    code, out, err = run_cli("bench", "model", "--scene", "cube", "--mode", "gouraud",
                             "--size", "48", "--runs", "2", "--no-verilator", "--json")
    assert code == 0, err
    fig = json.loads(out)
    for key in ("pixels_per_s", "triangles_per_s", "scene", "size", "triangles", "pixels",
                "seconds"):
        assert key in fig, key
    assert (fig["scene"], fig["size"], fig["mode"], fig["runs"]) == ("cube", 48, "gouraud", 2)
    scene, setup, _ = prepare("cube", "gouraud", 48)
    run = shade_geometry(quantize(scene.geometry), MODES["gouraud"], setup, scene)
    assert fig["pixels"] == len(run.fragment_arrays) and fig["triangles"] == run.polygons
    assert fig["pixels_per_s"] == pytest.approx(fig["pixels"] / fig["seconds"])
    code, out, err = run_cli("bench", "model", "--scene", "fill", "--no-verilator")
    assert code == 0 and "pixels/s" in out and "triangles/s" in out, err


def test_bench_model_beside_verilator():
    from hshade.sim.studies.bench import bench_model
    fig = bench_model("sphere", "phong", 64, runs=1)
    assert fig["verilator_pixels_per_s"] > 0 and fig["verilator_frames"] >= 1
    assert fig["model_over_verilator"] == pytest.approx(
        fig["pixels_per_s"] / fig["verilator_pixels_per_s"])


@pytest.mark.parametrize("args,words", [
    (["bench", "model", "--size", "0"], ["--size 0"]),
    (["bench", "model", "--size", "4096"], ["--size 4096"]),
    (["bench", "model", "--size", "0x16"], ["--size 0x16"]),
    (["bench", "model", "--runs", "0"], ["--runs", "not 0"]),
    (["bench", "model", "--runs", "101"], ["--runs", "not 101"]),
    (["bench", "model", "--mode", "gloss"], ["--mode", "gloss"]),
    (["bench", "model", "--scene", "teapot"], ["unknown scene 'teapot'"]),
    (["bench", "model", "--scene", "/nonexistent/x.toml"], ["/nonexistent/x.toml"]),
    (["bench", "sim", "--no-verilator"], ["--no-verilator", "bench model"]),
])
def test_bench_model_refuses_before_work(args, words, monkeypatch):
    forbid(monkeypatch, "hshade.sim.studies.bench.bench_model")
    forbid(monkeypatch, "hshade.sim.studies.bench.bench_sim")
    assert_refused(run_cli(*args), *words)


def test_the_example_of_docs_api_runs(tmp_path, monkeypatch, capsys):
    text = (DOCS / "api.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) == 1
    monkeypatch.chdir(tmp_path)
    exec(compile(blocks[0], "docs/api.md", "exec"), {"__name__": "docs_api"})
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == list(MODES)
    for line in lines:
        assert float(line.split()[1]) > 30, line
    for mode in MODES:
        assert os.path.getsize(tmp_path / f"torus_{mode}.png") > 0
        assert os.path.getsize(tmp_path / f"torus_{mode}_ideal.png") > 0
