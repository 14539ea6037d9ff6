"""Model of :mod:`hshade.hdl.vertex`: light passes, H-test, mode."""

import numpy as np

from ..formats import MODE_NAMES, MODE_PASSES, LightConfig
from .arith import as_int
from .light import light


__all__ = ["FLAT", "GOURAUD", "PHONG", "HTEST", "MODE_NAMES", "passes_of", "vertex_stage"]

_NUMBERS = {name: number for number, name in MODE_NAMES.items()}
FLAT, GOURAUD, PHONG, HTEST = (_NUMBERS[name] for name in ("flat", "gouraud", "phong", "htest"))


def passes_of(mode):
    """:data:`hshade.formats.MODE_PASSES` of each of ``mode``."""
    mode = as_int(mode)
    return np.array([MODE_PASSES[n] for n in range(len(MODE_PASSES))])[mode]


def vertex_stage(normals, face, mode, setup, cfg=LightConfig()):
    """For triangles with raw vertex ``normals`` (T, 3, 3), ``face`` normals
    (T, 3) and ``mode`` (T,): the vertex colours (T, 3, 3) and whether each
    is Phong-shaded (T,).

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
    phong = (mode == PHONG) | ((mode == HTEST) & highlight.any(axis=1))
    return rgb, phong
