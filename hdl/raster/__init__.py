"""The rasterizer: triangles in, the fragments the top-left rule gives them
out, one per cycle. Its model twin is :mod:`hshade.model.setup` and
:mod:`hshade.model.walker`; ``docs/raster.md`` derives the arithmetic.

=================  ============================================================
``records``        the layouts: a triangle, an edge's DDA state, a channel's
                   plane, the record, a span, a fragment; which step makes
                   each record field
``bundles``        the lane map (:data:`bundles.LANES`) and the set-up's
                   register bundles
``triangle``       the set-up's front: sort, differences, area, normalization
``issue``          eight lanes a triangle into the lane steps
``lanes``          the lanes through the one divider: edges' steps and
                   starts, gradients, start values
``gather``         the lanes into the record register; the set-up's busy
``setup``          :class:`TriangleSetup`, the three parts on two enables,
                   and its latency from a build
``walker``         :class:`SpanWalker`: records to fragments
``rasterizer``     :class:`Rasterizer`: the set-up feeding the walker
=================  ============================================================
"""

from .records import (screen_vertex_layout, tile_vertex_layout, edge_layout,
                      screen_triangle_layout, channel_layout, record_layout, span_layout,
                      fragment_layout, RECORD_PARTS, record_part)
from .bundles import LANES
from .setup import setup_latency, setup_stages, build_setup, TriangleSetup
from .walker import WALKER_STEPS, WALKER_LATENCY, SpanWalker
from .rasterizer import Rasterizer

__all__ = ["screen_vertex_layout", "tile_vertex_layout", "edge_layout", "screen_triangle_layout",
           "channel_layout", "record_layout", "span_layout", "fragment_layout", "RECORD_PARTS",
           "record_part", "LANES", "setup_latency", "setup_stages", "build_setup",
           "TriangleSetup", "WALKER_STEPS", "WALKER_LATENCY", "SpanWalker", "Rasterizer"]
