"""Image quality against the float64 ideal (a quick subset of ``hshade
quality``: one scene, one shininess)."""

import numpy as np

from hshade.model.ideal import psnr
from hshade.model.quality import scene_quality, threshold_sweep
from hshade.model.scene import Lighting, auto_threshold


def test_psnr():
    a = np.zeros((4, 4, 3))
    assert psnr(a, a) == float("inf")
    assert abs(psnr(a, a + 1) - 20 * np.log10(255)) < 1e-9


def test_auto_threshold_leaves_one_lsb_at_the_vertices():
    light = Lighting(specular=(0.6, 0.5, 0.4), shininess=32)
    t = auto_threshold(light)
    assert abs(0.6 * t ** 32 * 255 - 1.0) < 1e-9
    assert auto_threshold(Lighting(specular=(0.0, 0.0, 0.0))) == 0.0


def test_sphere_phong_meets_the_quality_target():
    q = scene_quality("sphere", 64, 32)
    assert q["phong"]["psnr_db"] >= 45 and q["phong"]["max_err_lsb"] <= 3
    assert q["htest"]["phong_fraction"] <= 1 / 3
    assert q["htest"]["psnr_vs_phong_db"] >= 40


def test_sweep_ends():
    rows = threshold_sweep("sphere", 32, 32, thresholds=[0.0, 1.0])
    assert rows[0]["phong_fraction"] > 0.5 and rows[1]["phong_fraction"] == 0.0
