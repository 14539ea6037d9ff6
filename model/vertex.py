"""Model of :mod:`hshade.hdl.vertex`: light passes, H-test, mode."""

import numpy as np

from ..formats import (DIFFUSE_LIMIT, MODE_NAMES, MODE_NUMBERS, MODE_PASSES, LightConfig,
                       diffuse_limit_thirds)
from .arith import as_int
from .light import light


__all__ = ["FLAT", "GOURAUD", "PHONG", "HTEST", "ADAPTIVE", "MODE_NAMES", "passes_of",
           "vertex_stage", "far_from_mean"]

FLAT, GOURAUD, PHONG, HTEST, ADAPTIVE = (
    MODE_NUMBERS[name] for name in ("flat", "gouraud", "phong", "htest", "adaptive"))


def passes_of(mode):
    """:data:`hshade.formats.MODE_PASSES` of each of ``mode``."""
    mode = as_int(mode)
    return np.array([MODE_PASSES[n] for n in range(len(MODE_PASSES))])[mode]


def far_from_mean(centroid_rgb, vertex_rgb, diffuse_limit):
    """Per triangle, whether the centroid's colour (T, 3) differs from the
    mean of its vertex colours (T, 3, 3), what Gouraud shades there, by
    more than ``diffuse_limit`` LSB in a channel: |3 c - sum| > 3 E, as the
    RTL compares it (in thirds of an LSB, no division; E a whole number of
    thirds, :func:`~hshade.formats.diffuse_limit_thirds`)."""
    diff = 3 * as_int(centroid_rgb) - as_int(vertex_rgb).sum(axis=1)
    return (np.abs(diff) > diffuse_limit_thirds(diffuse_limit)).any(axis=1)


def vertex_stage(normals, face, mode, setup, cfg=LightConfig(), diffuse_limit=DIFFUSE_LIMIT):
    """For triangles with raw vertex ``normals`` (T, 3, 3), ``face`` normals
    (T, 3: the centroid normal in adaptive mode) and ``mode`` (T,): the
    vertex colours (T, 3, 3) and whether each is Phong-shaded (T,).

    Colours of a Phong triangle are not used; the RTL leaves whatever its
    registers held, so they are reported as the model's vertex lighting and
    not compared.
    """
    normals, face, mode = as_int(normals), as_int(face), as_int(mode)
    count = len(mode)
    vertex_rgb, highlight = light(normals.reshape(-1, 3), setup, cfg) if count else (
        np.zeros((0, 3), np.int64), np.zeros(0, bool))
    vertex_rgb = vertex_rgb.reshape(count, 3, 3)
    highlight = highlight.reshape(count, 3)
    face_rgb, _ = light(face, setup, cfg) if count else (np.zeros((0, 3), np.int64), None)
    rgb = np.where((mode == FLAT)[:, None, None], face_rgb[:, None, :], vertex_rgb)
    tested = (mode == HTEST) | (mode == ADAPTIVE)
    far = far_from_mean(face_rgb, vertex_rgb, diffuse_limit)
    phong = (mode == PHONG) | (tested & highlight.any(axis=1)) | ((mode == ADAPTIVE) & far)
    return rgb, phong
