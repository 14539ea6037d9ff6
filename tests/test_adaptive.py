"""The adaptive test (mode ``adaptive``): the H-test, or Phong where the
centroid's lit colour is more than E LSB from the mean of the vertices'.

The decision by name at its limits in the model and the RTL vertex stage;
the host's centroid normal; the threshold rule; the module in both engines
against the model; the quality report's figures against the targets; the
cycles a polygon costs."""

from fractions import Fraction
import math

import numpy as np
import pytest

from hshade.formats import (DIFFUSE_LIMIT, DIFFUSE_LIMIT_BOUND, MODE_NUMBERS, NORMAL,
                            diffuse_limit_thirds)
from hshade.model.host import centroid_normals, command_faces, normal_spread
from hshade.model.light import LightSetup
from hshade.model.scene import (Lighting, auto_threshold, builtin_scene, mode_threshold,
                                spread_threshold)
from hshade.formats import ShaderConfig
from hshade.model.vertex import ADAPTIVE, GOURAUD, far_from_mean, vertex_stage


# -- the decision ---------------------------------------------------------------

def _colours(centroid, mean_of):
    """A centroid colour and three vertex colours whose sum is ``mean_of``
    per channel (the vertices share it as evenly as integers can)."""
    vertices = np.array([[s // 3 + (k < s % 3) for s in mean_of] for k in range(3)])
    return np.array([centroid]), vertices[None]


@pytest.mark.parametrize("centroid,sums,far", [
    ((100, 50, 20), (300, 150, 60), False),           # equal to the mean
    ((105, 50, 20), (300, 150, 60), False),           # exactly E above: 3c - sum = 3E
    ((95, 50, 20), (300, 150, 60), False),            # exactly E below
    ((105, 50, 20), (299, 150, 60), True),            # a third of an LSB over
    ((100, 50, 14), (300, 150, 60), True),            # one channel, below
    ((0, 0, 0), (255 * 3, 0, 0), True),               # the extremes
    ((255, 255, 255), (255 * 3,) * 3, False),
])
def test_far_from_mean_at_its_limits(centroid, sums, far):
    """|3 c - sum| > 3 E in any channel, exact in thirds of an LSB (E = 5)."""
    c, v = _colours(centroid, sums)
    assert far_from_mean(c, v, 5).tolist() == [far]


def test_diffuse_limit_zero_sends_any_difference_to_phong():
    c, v = _colours((100, 50, 20), (301, 150, 60))
    assert far_from_mean(c, v, 0).tolist() == [True]
    assert far_from_mean(c, v, 1).tolist() == [False]


@pytest.mark.parametrize("sums,far", [((281, 0, 0), False), ((280, 0, 0), True)])
def test_diffuse_limit_in_thirds(sums, far):
    """The default E, 19/3 LSB: 3 c - sum = 19 is within it, 20 is not."""
    c, v = _colours((100, 0, 0), sums)
    assert DIFFUSE_LIMIT == Fraction(19, 3)
    assert far_from_mean(c, v, DIFFUSE_LIMIT).tolist() == [far]


@pytest.mark.parametrize("value,error", [
    (6.5, TypeError), (True, TypeError), (Fraction(13, 2), ValueError), (-1, ValueError),
    (256, ValueError)])
def test_bad_diffuse_limit(value, error):
    """E is a whole number of thirds of an LSB from 0 to 255, checked where
    a build or the model takes it, in one line naming it."""
    from hshade.hdl.vertex import VertexStage
    from unbuilt import unbuilt
    with pytest.raises(error, match="diffuse_limit"):
        ShaderConfig(diffuse_limit=value)
    with unbuilt(), pytest.raises(error, match="diffuse_limit"):
        VertexStage(diffuse_limit=value)
    assert diffuse_limit_thirds(Fraction(19, 3)) == 19 and diffuse_limit_thirds(5) == 15


def _tilted(n, angle):
    """NORMAL raw of unit normals ``angle`` radians from +z, spread round it."""
    phis = np.arange(n) * 2 * np.pi / n
    return NORMAL.quantize(np.stack([np.sin(angle) * np.cos(phis), np.sin(angle) * np.sin(phis),
                                     np.full(n, np.cos(angle))], axis=1))


def test_curved_polygon_goes_phong_and_flat_one_stays_gouraud():
    """A polygon whose vertex normals spread wide is far at its centroid
    (Gouraud's error there); one whose normals are equal is not. The light
    comes from the side, so no vertex passes N·H > T: only the centroid
    test decides."""
    setup = LightSetup(light=tuple(NORMAL.quantize([0.6, 0.0, 0.8])),
                       half=tuple(NORMAL.quantize([0.0, 0.8, -0.6])),
                       ambient=(0, 0, 0), diffuse=(3000, 3000, 3000), specular=(0, 0, 0),
                       exponent=32, threshold=(1 << 16) - 1)
    curved, flat = _tilted(3, 1.0), _tilted(3, 0.0)
    normals = np.stack([curved, flat])
    face = centroid_normals(normals)
    for mode, want in ((ADAPTIVE, [True, False]), (GOURAUD, [False, False])):
        _, phong = vertex_stage(normals, face, np.full(2, mode), setup)
        assert phong.tolist() == want


# -- the host ---------------------------------------------------------------------

def test_centroid_normal_is_the_normalized_mean():
    rng = np.random.default_rng(4)
    n = rng.normal(size=(200, 3, 3))
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    raw = NORMAL.quantize(n)
    got = NORMAL.to_float(centroid_normals(raw))
    mean = NORMAL.to_float(raw).mean(axis=1)
    want = mean / np.linalg.norm(mean, axis=1, keepdims=True)
    assert np.abs(got - want).max() <= 0.5 / NORMAL.one + 1e-12
    assert np.abs(np.linalg.norm(got, axis=1) - 1).max() < 2e-4


def test_centroid_of_normals_that_cancel():
    """Three normals whose mean is zero: a unit normal all the same (+z)."""
    raw = NORMAL.quantize(np.array([[[1, 0, 0], [-1, 0, 0], [0, 0, 0]]], float))
    assert centroid_normals(raw).tolist() == [[0, 0, NORMAL.one]]


def test_adaptive_commands_carry_the_centroid_normal():
    """The face field: the centroid normal in adaptive mode, the face
    normal in every other."""
    scene = builtin_scene("sphere", 32)
    q = scene.quantize()
    modes = np.arange(len(q)) % len(MODE_NUMBERS)
    face = command_faces(q, modes)
    adaptive = modes == MODE_NUMBERS["adaptive"]
    assert (face[adaptive] == centroid_normals(q.normals)[adaptive]).all()
    assert (face[~adaptive] == q.face[~adaptive]).all()


def test_normal_spread_is_the_widest_vertex_from_the_centroid():
    """Three normals 0.3 rad from +z spread round it: each is 0.3 rad from
    their centroid normal; equal normals spread by nothing."""
    spread = normal_spread(np.stack([_tilted(3, 0.3), _tilted(3, 0.0)]))
    assert spread[0] == pytest.approx(0.3, abs=1e-3)
    assert spread[1] == pytest.approx(0.0, abs=1e-3)


def test_every_interior_normal_is_within_the_spread_of_a_vertex():
    """The property the threshold rests on: any normal a Phong pixel of the
    polygon lights (the interpolated one, normalized) is within the
    polygon's spread of one of its vertex normals, on random polygons."""
    rng = np.random.default_rng(12)
    for _ in range(200):
        tilt = rng.uniform(0.02, 0.5)
        n = _tilted(3, tilt) + rng.integers(-800, 800, (3, 3))
        unit = NORMAL.to_float(n) / np.linalg.norm(NORMAL.to_float(n), axis=1, keepdims=True)
        weights = rng.dirichlet(np.ones(3), 64)
        inside = weights @ unit
        inside /= np.linalg.norm(inside, axis=1, keepdims=True)
        nearest = np.arccos(np.clip(inside @ unit.T, -1, 1)).min(axis=1)
        assert nearest.max() <= normal_spread(n[None])[0] * 1.01


def test_adaptive_threshold_is_the_frames_widest_spread():
    """T for the adaptive test is cos of the frame's widest polygon spread,
    from its normals (which it needs); the H-test's stays the material's;
    a scene's own T is kept."""
    scene = builtin_scene("sphere", 32)
    normals = scene.quantize().normals
    t = mode_threshold(scene.lighting, "adaptive", normals)
    assert t == spread_threshold(normals) == pytest.approx(math.cos(normal_spread(normals).max()))
    assert mode_threshold(scene.lighting, "htest", normals) == auto_threshold(scene.lighting)
    with pytest.raises(ValueError, match="normals"):
        mode_threshold(scene.lighting, "adaptive")
    own = Lighting(threshold=0.5)
    assert mode_threshold(own, "adaptive") == 0.5
    assert spread_threshold(np.zeros((0, 3, 3), np.int64)) == 1.0
    assert DIFFUSE_LIMIT_BOUND <= DIFFUSE_LIMIT


def test_adaptive_mode_of_the_cli(tmp_path, capsys):
    from hshade.sim.cli import main
    out = tmp_path / "a.png"
    assert main(["render", "--scene", "torus", "--mode", "adaptive", "--engine", "model",
                 "-o", str(out)]) == 0
    assert "adaptive" in capsys.readouterr().out and out.exists()


# -- the module --------------------------------------------------------------------

@pytest.mark.parametrize("scene", ["torus", "square10"])
def test_module_in_adaptive_mode(scene):
    """The RTL in both engines against the model, with stalls, on a curved
    mesh and on flat squares."""
    from hshade.sim.render import prepare
    from test_shader import cosim_frame
    _, _, commands = prepare(scene, "adaptive")
    model, run = cosim_frame(commands, name=f"{scene}_adaptive", stall=0.2, seed=9)
    assert len(model.fragments) > 1000


def test_a_polygon_costs_one_pass_more():
    """Four light passes, the vertex unit busy 8 cycles a polygon against
    Gouraud's 6: behind square10's pixels that costs nothing at steady
    state, and the frame the one pass's 2 cycles of latency."""
    from hshade.sim.render import report
    from hshade.sim.flow.schedule import schedule
    by_mode = schedule("shader")["latency_by_mode"]
    assert by_mode["adaptive"] - by_mode["gouraud"] == 2
    adaptive = report("square10", "adaptive", "verilator")
    gouraud = report("square10", "gouraud", "verilator")
    assert adaptive["steady_cycles_per_pixel"] == gouraud["steady_cycles_per_pixel"] == 2.0
    assert adaptive["total_cycles"] - gouraud["total_cycles"] == 2


# -- quality -------------------------------------------------------------------------

@pytest.fixture(scope="module")
def quality():
    from hshade.model.quality import quality_report
    return quality_report(size=64)


def test_quality_report_has_the_adaptive_mode(quality):
    fields = {"phong_fraction", "psnr_vs_phong_db", "psnr_db", "max_err_lsb", "threshold",
              "diffuse_limit_lsb"}
    for by_n in quality["scenes"].values():
        for modes in by_n.values():
            assert fields <= set(modes["adaptive"])
            assert modes["adaptive"]["diffuse_limit_lsb"] == pytest.approx(19 / 3, abs=1e-4)
    assert set(quality["untuned"]) == {"icosphere3", "ellipsoid"}
    for by_n in quality["adaptive_bound"].values():
        for fig in by_n.values():
            assert fig["diffuse_limit_lsb"] == DIFFUSE_LIMIT_BOUND
    assert quality["adaptive_sweeps"].keys() == quality["sweeps"].keys()


@pytest.mark.parametrize("scene", ["sphere", "torus", "capsule", "icosphere3", "ellipsoid"])
@pytest.mark.parametrize("n", ["8", "32", "128"])
def test_adaptive_meets_the_targets(quality, scene, n):
    """At most a third of the polygons Phong and at least 42 dB against
    all-Phong, on the meshes E was tuned on (sphere, torus), the capsule
    and two meshes it was not."""
    figures = quality["scenes"][scene][n]["adaptive"]
    assert figures["phong_fraction"] <= 1 / 3
    assert figures["psnr_vs_phong_db"] >= 42


def test_the_bound_keeps_42_db_everywhere(quality):
    """E = 2, the bound from the quality target alone, holds 42 dB on every
    mesh at every n, at the cost of the Phong budget."""
    figures = [fig for by_n in quality["adaptive_bound"].values() for fig in by_n.values()]
    assert min(fig["psnr_vs_phong_db"] or 99 for fig in figures) >= 42
    assert max(fig["phong_fraction"] for fig in figures) > 1 / 3
