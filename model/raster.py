"""Model of :mod:`hshade.hdl.raster.rasterizer`: triangles to fragments,
the set-up (:mod:`.setup`) feeding the span walker (:mod:`.walker`). So that
the rasterizer's model is imported from one place, this module also holds
the names of the walker and of its two measuring modules:

====================  ==========================================================
``walker``            set-up records to fragments (:func:`walk`, :func:`spans`)
``raster_exact``      the exact references: top-left coverage from exact edge
                      functions, float64 interpolation
``raster_accuracy``   the rasterizer's measured accuracy against them
====================  ==========================================================
"""

import numpy as np

from ..formats import RasterConfig
from .setup import setup
from .walker import FRAGMENT_FIELDS, spans, walk, raw_values, fragment_payloads
from .raster_exact import coverage_exact, spans_exact, interpolate_exact
from .raster_accuracy import (ACCURACY_KINDS, far_end_triangle, raster_accuracy,
                              EXTREME_PATTERNS, STEEP_EXAMPLE, reciprocal_error, AREA2_MAX,
                              reciprocal_error_range, ACCURACY_COUNT, accuracy_set,
                              triangle_error, error_bound, ACCURACY_VIEWPORTS, viewport_errors,
                              raster_error_figures)


__all__ = ["FRAGMENT_FIELDS", "spans", "walk", "raw_values", "rasterize", "fragment_payloads",
           "coverage_exact", "spans_exact", "interpolate_exact", "ACCURACY_KINDS",
           "far_end_triangle", "raster_accuracy", "EXTREME_PATTERNS", "STEEP_EXAMPLE",
           "reciprocal_error", "AREA2_MAX", "reciprocal_error_range", "ACCURACY_COUNT",
           "accuracy_set", "triangle_error", "error_bound", "ACCURACY_VIEWPORTS",
           "viewport_errors", "raster_error_figures"]


def rasterize(triangles, cfg=RasterConfig(), origin=(0, 0)):
    """Fragments of ``triangles`` in order: ``(frags, source)`` with
    ``source[k]`` the index of the triangle fragment k came from; in the
    coordinates of the tile at ``origin`` (:func:`~.setup.setup`)."""
    frags, source = [], []
    for t, tri in enumerate(triangles):
        rec = setup(tri, cfg, origin)
        if rec is None:
            continue
        f = walk(rec, cfg)
        frags.append(f)
        source.append(np.full(len(f), t))
    if not frags:
        return np.zeros((0, len(FRAGMENT_FIELDS)), np.int64), np.zeros(0, np.int64)
    return np.concatenate(frags), np.concatenate(source)
