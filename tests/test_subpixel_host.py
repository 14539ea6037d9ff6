"""The host side of subpixel vertices: rounding to S fractional bits, the
ideal renderer's two geometries, the quality and rotation figures and the
``--param subpixel_bits`` of the commands that render."""

import dataclasses
import json

import numpy as np
import pytest

from hshade.formats import MAX_SUBPIXEL_BITS, screen_format
from hshade.model.clip import FORMAT_BOX, clip_geometry, format_box
from hshade.model.host import Geometry, quantize, signed_area
from hshade.model.ideal import ideal_owners, render_ideal
from hshade.model.light import LightSetup
from hshade.model.quality import edge_pixels, visible_polygons
from hshade.model.rotation import rotation_figures, rotation_runs, turned
from hshade.model.scene import Scene, SceneError, auto_threshold, builtin_scene
from hshade.model.shader import shade_geometry
from hshade.formats import ShaderConfig
from hshade.sim.render import run_frame

from test_cli import assert_refused, forbid, run_cli


def _geometry(xy):
    """Triangles at ``xy`` (T, 3, 2) facing the viewer, with a normal each."""
    xy = np.asarray(xy, np.float64)
    count = len(xy)
    normals = np.tile([0.0, 0.0, 1.0], (count, 3, 1))
    return Geometry(xy=xy, depth=np.full((count, 3), 0.5), normals=normals,
                    face=normals[:, 0])


def _model_run(scene, quantized):
    setup = LightSetup.from_lighting(scene.lighting, threshold=auto_threshold(scene.lighting))
    return shade_geometry(quantized, 1, setup, ShaderConfig.of(scene))


# -- quantize ------------------------------------------------------------------

def test_positions_round_half_up_to_subpixel_bits():
    xy = [[[1 / 32, 2.0 + 3 / 64], [10.49, 0.0], [0.0, 7 - 1 / 32]]]
    q = quantize(_geometry(xy), 4)
    assert q.subpixel_bits == 4
    np.testing.assert_equal(q.xy, np.floor(np.array(xy) * 16 + 0.5).astype(np.int64))
    np.testing.assert_equal(q.xy[0, 0], [1, 33])                      # the ties go up
    np.testing.assert_equal(q.pixels, q.xy / 16)


def test_whole_pixels_are_as_before():
    scene = builtin_scene("torus", 48)
    clipped, _ = clip_geometry(scene.geometry, FORMAT_BOX)
    q = quantize(scene.geometry)
    assert q.subpixel_bits == 0 and format_box(0) == FORMAT_BOX
    np.testing.assert_equal(q.xy, np.floor(clipped.xy + 0.5).astype(np.int64))


@pytest.mark.parametrize("bits", [0, 4, MAX_SUBPIXEL_BITS])
def test_positions_are_clipped_to_the_format(bits):
    xy = [[[-5000.0, 10.0], [5000.0, 20.0], [30.0, 6000.0]]]
    q = quantize(_geometry(xy), bits)
    screen = screen_format(bits)
    assert q.xy.min() >= screen.raw_min and q.xy.max() <= screen.raw_max
    # the planes are the format's limits: a vertex made on one has them exactly
    assert q.xy[..., 0].max() == screen.raw_max and q.xy[..., 0].min() == screen.raw_min
    assert format_box(bits).hi[0] == screen.raw_max / screen.one


@pytest.mark.parametrize("bits,error", [(9, ValueError), (-1, ValueError), (2.0, TypeError),
                                        (True, TypeError)])
def test_bad_subpixel_bits_are_refused(bits, error):
    with pytest.raises(error, match="subpixel_bits"):
        quantize(_geometry([[[0, 0], [4, 0], [0, 4]]]), bits)
    with pytest.raises(SceneError, match=r"^scene 'x': subpixel_bits .*"):
        Scene("x", 8, _geometry([[[0, 0], [4, 0], [0, 4]]]), subpixel_bits=bits)


def test_a_scene_quantizes_to_its_bits():
    scene = dataclasses.replace(builtin_scene("sphere", 32), subpixel_bits=3)
    q = scene.quantize()
    assert q.subpixel_bits == 3
    np.testing.assert_equal(q.xy, quantize(scene.geometry, 3).xy)
    assert ShaderConfig.of(scene).subpixel_bits == 3


# -- the ideal renderer ------------------------------------------------------------

@pytest.mark.parametrize("name", ["torus", "sphere"])
@pytest.mark.parametrize("bits", [1, 4, 8])
def test_rounded_coverage_is_the_models(name, bits):
    scene = dataclasses.replace(builtin_scene(name, 40), subpixel_bits=bits)
    q = scene.quantize()
    run = _model_run(scene, q)
    _, covered, _ = render_ideal(scene, q, "gouraud", threshold=0.5)
    np.testing.assert_equal(covered, run.buffers.depth < run.buffers.cfg.clear_depth)
    np.testing.assert_equal(ideal_owners(scene, q), visible_polygons(run))


def test_centres_on_vertices_and_edges_follow_the_top_left_rule():
    """A grid of half-pixel squares, two triangles each, every vertex on a
    pixel centre (S = 1): each edge, horizontal, vertical or diagonal,
    passes through centres, and each centre is a vertex of up to six
    triangles. Every pixel inside is covered once, by the triangle the
    model gives it."""
    corners = np.arange(4, 13) + 0.5                      # pixel centres 4.5 .. 12.5
    xy = []
    for y0, y1 in zip(corners[:-1], corners[1:]):
        for x0, x1 in zip(corners[:-1], corners[1:]):
            xy += [[[x0, y0], [x1, y1], [x1, y0]], [[x0, y0], [x0, y1], [x1, y1]]]
    geometry = _geometry(xy)
    assert (signed_area(geometry.xy) > 0).all()
    scene = Scene("grid", 16, geometry, subpixel_bits=1)
    q = scene.quantize()
    run = _model_run(scene, q)
    owner = ideal_owners(scene, q)
    np.testing.assert_equal(owner, visible_polygons(run))
    covered = owner >= 0
    # the centres 4.5 .. 11.5 of the columns and rows 4..11: the top and
    # left sides are the grid's, the bottom and right ones are not
    expected = np.zeros((16, 16), bool)
    expected[4:12, 4:12] = True
    np.testing.assert_equal(covered, expected)
    assert len(run.fragment_arrays.x) == expected.sum()        # each pixel once


def test_float_and_rounded_agree_on_whole_pixel_geometry():
    scene = builtin_scene("square10", 48)
    q = scene.quantize()
    for mode in ("flat", "phong"):
        rounded = render_ideal(scene, q, mode, threshold=0.5)
        unrounded = render_ideal(scene, q, mode, threshold=0.5, geometry="float")
        for a, b in zip(rounded, unrounded):
            np.testing.assert_equal(a, b)
    with pytest.raises(ValueError, match="geometry must be one of"):
        render_ideal(scene, q, "flat", threshold=0.5, geometry="exact")


def test_edge_pixels():
    owner = np.full((6, 6), -1)
    owner[2:5, 1:3], owner[2:5, 3:5] = 0, 1
    edge = edge_pixels(owner)
    assert edge[3, 2] and edge[3, 3] and edge[1, 1] and not edge[0, 0]
    assert not edge_pixels(np.zeros((4, 4), int)).any()


# -- the rotation test -------------------------------------------------------------

def test_a_turn_about_the_view_axis_turns_the_normals_with_the_positions():
    """On a sphere about the frame's centre the vertex normals point away
    from it on screen (x right, y up in view space, y down on screen): they
    still do after a turn."""
    scene = builtin_scene("sphere", 64)
    centre = (32.0, 32.0)
    geo = turned(scene.geometry, 37.0, centre)
    offset = (geo.xy - centre).reshape(-1, 2)
    normal = geo.normals.reshape(-1, 3)[:, :2] * [1, -1]
    cross = offset[:, 0] * normal[:, 1] - offset[:, 1] * normal[:, 0]
    assert np.abs(cross).max() < 0.1 * np.abs(offset).max()
    np.testing.assert_allclose(signed_area(geo.xy), signed_area(scene.geometry.xy))
    back = turned(turned(scene.geometry, 90.0, centre), -90.0, centre)
    np.testing.assert_allclose(back.xy, scene.geometry.xy, atol=1e-9)
    np.testing.assert_allclose(back.normals, scene.geometry.normals, atol=1e-12)


def test_rotation_figures_of_a_few_frames():
    scene = builtin_scene("torus", 48)
    runs = rotation_runs(scene, (0, 4), frames=3, step=0.5)
    assert [r.subpixel_bits for r in runs] == [0, 4, None]
    figures = rotation_figures(runs[1], runs[-1])
    assert set(figures) >= {"max_count_step", "min_psnr_db", "unchanged_pairs", "max_count_err",
                            "max_step_err"}
    assert len(figures["counts"]) == 3


# -- the command line ------------------------------------------------------------

def test_quality_of_the_float_geometry():
    code, out, err = run_cli("quality", "--size", "32", "--geometry", "float", "--param",
                             "subpixel_bits=4", "--json")
    assert code == 0, err
    rep = json.loads(out)
    assert rep["geometry"] == "float" and rep["subpixel_bits"] == 4
    assert set(rep) >= {"size", "scenes", "normalize_off", "sweeps", "coverage"}
    for name, cov in rep["coverage"].items():
        assert 0 <= cov["edge_pixel_diff"] <= 1 and cov["edge_pixels"] > 0, name
        assert "psnr_db" in rep["scenes"][name]["32"]["phong"]


def test_quality_of_the_rounded_geometry_has_no_edge_difference():
    code, out, err = run_cli("quality", "--size", "32", "--param", "subpixel_bits=2", "--json")
    assert code == 0, err
    assert all(cov["edge_pixel_diff"] == 0 for cov in json.loads(out)["coverage"].values())


def test_render_with_subpixel_bits(tmp_path):
    out = tmp_path / "x.png"
    code, text, err = run_cli("render", "--scene", "torus", "--mode", "phong", "--engine",
                              "model", "--size", "48", "--tile", "32x32", "-o", out, "--param",
                              "subpixel_bits=4")
    assert code == 0, err
    assert out.stat().st_size > 0
    whole = run_frame("torus", "phong", "model", size=48, tile=None, subpixel_bits=4)
    tiled = run_frame("torus", "phong", "model", size=48, tile=(32, 32), subpixel_bits=4)
    np.testing.assert_equal(whole.rgb, tiled.rgb)


def test_rotation_command(tmp_path):
    strip = tmp_path / "strip.png"
    code, out, err = run_cli("rotation", "--size", "48", "--frames", "3", "--param",
                             "subpixel_bits=4", "--strip", strip, "--json")
    assert code == 0, err
    rep = json.loads(out)
    assert list(rep["runs"]) == ["0", "4", "float"]
    assert strip.stat().st_size > 0
    code, out, err = run_cli("rotation", "--size", "32", "--frames", "2")
    assert code == 0 and "max count step" in out, err


_RENDER = ["render", "--scene", "cube", "--mode", "flat", "-o", "x.png"]
_REPORT = ["report", "--scene", "cube", "--mode", "flat"]


@pytest.mark.parametrize("command,target", [
    (_RENDER, "hshade.sim.render.run_frame"),
    (_REPORT, "hshade.sim.render.report"),
    (["quality"], "hshade.model.quality.quality_report"),
    (["rotation"], "hshade.model.rotation.rotation_runs"),
])
@pytest.mark.parametrize("param,words", [
    ("subpixel_bits=9", ["--param subpixel_bits", "not 9"]),
    ("subpixel_bits=x", ["--param subpixel_bits", "not 'x'"]),
    ("subpixel_bits=true", ["--param subpixel_bits", "not True"]),
    ("width=32", ["--param width", "this command takes --param subpixel_bits"]),
    ("subpixel_bits", ["--param wants key=value", "'subpixel_bits'"]),
])
def test_bad_params_are_refused_before_work(command, target, param, words, tmp_path,
                                            monkeypatch):
    monkeypatch.chdir(tmp_path)
    forbid(monkeypatch, target)
    assert_refused(run_cli(*command, "--param", param), *words)
    assert list(tmp_path.iterdir()) == []


def test_the_rtl_engine_draws_subpixel_vertices(tmp_path):
    """The RTL engine's frame is the model's, and ``report`` (which checks
    the RTL's fragments against the model's) runs."""
    paths = {}
    for engine in ("model", "rtl"):
        paths[engine] = tmp_path / f"{engine}.png"
        code, _, err = run_cli("render", "--scene", "sphere", "--mode", "phong", "--size", "20",
                               "--tile", "20x20", "--engine", engine, "-o", paths[engine],
                               "--param", "subpixel_bits=4")
        assert code == 0, err
    assert paths["model"].read_bytes() == paths["rtl"].read_bytes()
    code, out, err = run_cli("report", "--scene", "sphere", "--mode", "gouraud", "--size", "20",
                             "--tile", "20x20", "--param", "subpixel_bits=4", "--json")
    assert code == 0, err
    assert json.loads(out)["pixels"] > 0
