"""Tiles at the rasterizer: a tile at any origin draws exactly the pixels,
depths and attributes that the whole frame has in its window.

* the model: the fragments of a ``w`` x ``h`` tile at ``origin``, moved
  by the origin, equal those of a frame of ``origin + (w, h)`` in one
  viewport, cut to the window; for triangles over the whole coordinate
  range, tiles at the far corner of the 2048 x 2048 frame, and every named
  degenerate case;
* the RTL: set-up records and fragment streams at several origins against
  the model, with random gaps and stalls.
"""

import numpy as np
import pytest

from hshade.formats import RasterConfig
from hshade.hdl.raster import Rasterizer, TriangleSetup, record_part
from hshade.model.fast import rasterize_many
from hshade.model.raster import fragment_payloads, rasterize
from hshade.model.setup import record_payload, setup
from hshade.sim.engines.harness import cosim

from raster_cases import DEGENERATE, random_triangles, tri


#: (origin, tile): the frame's corners, a tile across the middle, one
#: beyond every vertex's reach, odd sizes.
TILES = [((0, 0), (64, 64)), ((1984, 1984), (64, 64)), ((2040, 2046), (8, 2)),
         ((1000, 37), (48, 40)), ((5, 1900), (33, 64)), ((1500, 0), (64, 17))]


def window(frags, origin, size):
    """The fragments of a frame (one viewport from (0, 0)) inside the tile
    at ``origin`` of ``size``, in their order."""
    (ox, oy), (w, h) = origin, size
    x, y = frags[:, 0], frags[:, 1]
    return frags[(x >= ox) & (x < ox + w) & (y >= oy) & (y < oy + h)]


def tiled(tris, origin, size, raster=rasterize_many):
    """The tile's fragments at frame coordinates."""
    cfg = RasterConfig(width=size[0], height=size[1])
    frags, _ = raster(tris, cfg, origin)
    return frags + np.array([origin[0], origin[1], 0, 0, 0, 0, 0], np.int64)


def frame(tris, origin, size, raster=rasterize_many):
    """The whole frame up to the tile's far corner, in one viewport, cut to
    the tile (a few triangles at a time: one may cover millions of the
    frame's pixels)."""
    cfg = RasterConfig(width=origin[0] + size[0], height=origin[1] + size[1])
    parts = [window(raster(tris[k:k + 4], cfg)[0], origin, size)
             for k in range(0, len(tris), 4)]
    return np.concatenate(parts)


def near(origin, size, count, seed, spread):
    """Random triangles with a vertex near the tile and the others up to
    ``spread`` away (clipped to the coordinate range)."""
    rng = np.random.default_rng(seed)
    tris = random_triangles(count, seed, "small", size=8)
    centre = np.array(origin) + np.array(size) // 2
    for t in tris:
        pts = centre + rng.integers(-spread, spread + 1, (3, 2))
        pts[0] = centre + rng.integers(-size[0], size[0] + 1, 2)
        for v, (x, y) in zip(t["v"], np.clip(pts, -2048, 2047)):
            v["x"], v["y"] = int(x), int(y)
    return tris


@pytest.mark.parametrize("origin,size", TILES)
def test_model_tile_is_the_frames_window(origin, size):
    tris = (near(origin, size, 150, 1, 40) + near(origin, size, 40, 2, 4000)
            + random_triangles(20, 3, "anywhere"))
    expected = frame(tris, origin, size)
    got = tiled(tris, origin, size)
    assert len(got) == len(expected) > 0
    np.testing.assert_array_equal(got, expected)


def test_model_tile_degenerate_cases():
    """Every named degenerate case, in tiles across its pixels."""
    tris = [t for case in DEGENERATE.values() for t in case]
    for origin in [(0, 0), (16, 8), (40, 40), (63, 0)]:
        np.testing.assert_array_equal(tiled(tris, origin, (24, 24)),
                                      frame(tris, origin, (24, 24)))


def test_reference_model_takes_the_origin():
    """The per-triangle model and the arrays model agree in a tile."""
    tris = near((1200, 700), (64, 64), 80, 4, 300)
    np.testing.assert_array_equal(tiled(tris, (1200, 700), (64, 64), rasterize),
                                  tiled(tris, (1200, 700), (64, 64)))


def test_a_triangle_far_left_and_above_costs_no_row():
    """The set-up starts at the tile's first row: the record of a triangle
    from the frame's far corner begins at row 0 of the tile."""
    t = tri((-2048, -2048), (2047, -2000), (1990, 2047))
    rec = setup(t, RasterConfig(), (1984, 1984))
    assert rec is not None and rec.y_start == 0


def set_origin(dut, origin):
    """A ``setup`` hook for :func:`~hshade.sim.engines.harness.run_stream`: the
    origin on ``dut.origin`` before the first triangle."""
    async def setup(ctx):
        ctx.set(dut.origin, {"x": origin[0], "y": origin[1]})
    return setup


@pytest.mark.parametrize("origin", [(0, 0), (2047, 2047), (640, 1000), (1984, 13)])
def test_rtl_setup_records_at_an_origin(origin):
    tris = near(origin, (64, 64), 120, 5, 3000) + random_triangles(40, 6, "anywhere")
    recs = [setup(t, RasterConfig(), origin) for t in tris]
    expected = [record_payload(r) for r in recs if r is not None]
    kept = [k for k, r in enumerate(recs) if r is not None]
    dut = TriangleSetup(RasterConfig())
    cosim(dut, tris, expected, name=f"setup_origin_{origin[0]}_{origin[1]}", seed=7,
          n_outputs=len(expected), extra_cycles=60, setup=set_origin(dut, origin),
          describe=lambda k: f"triangle {kept[k]} {tris[kept[k]]} at origin {origin}",
          part_of=record_part)


@pytest.mark.parametrize("origin,size", [((1984, 1984), (64, 64)), ((700, 300), (40, 24))])
def test_rtl_fragments_at_an_origin(origin, size):
    tris = near(origin, size, 60, 8, 30) + near(origin, size, 10, 9, 2500)
    cfg = RasterConfig(width=size[0], height=size[1])
    frags, source = rasterize_many(tris, cfg, origin)
    dut = Rasterizer(width=size[0], height=size[1])
    cosim(dut, tris, fragment_payloads(frags), name=f"raster_origin_{origin[0]}", seed=10,
          n_outputs=len(frags), extra_cycles=60,
          setup=set_origin(dut, origin),
          describe=lambda k: f"triangle {int(source[k])} at origin {origin}")
