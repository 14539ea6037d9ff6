"""Triangles and depth-unit drivers shared by test_raster.py and
test_depth.py: the named degenerate cases, random triangles by kind, the
watertightness meshes, and the clear / read-out hooks of the depth unit."""

import math

import numpy as np

from hshade.hdl.depth import DepthCommand
from hshade.model.setup import triangle_payload
from hshade.sim.engines.harness import receive, send


def tri(a, b, c, *, z=(1000, 2000, 3000), attrs=None, tag=0):
    """A triangle from three (x, y) and the vertices' depths and attributes
    (default: a Gouraud-like RGB ramp)."""
    attrs = attrs if attrs is not None else [(255, 0, 0), (0, 255, 0), (0, 0, 255)]
    return triangle_payload([(x, y, zz) for (x, y), zz in zip((a, b, c), z)], attrs, tag)


#: name -> triangles. Each case is followed by a sentinel triangle in the
#: tests, so that a walker that hung on the case would never emit the
#: sentinel's fragments.
DEGENERATE = {
    "zero_area_diagonal": [tri((0, 0), (10, 10), (20, 20)), tri((20, 20), (0, 0), (10, 10))],
    "collinear_horizontal": [tri((0, 5), (10, 5), (30, 5))],
    "collinear_vertical": [tri((7, 0), (7, 10), (7, 40))],
    "three_equal_vertices": [tri((5, 5), (5, 5), (5, 5)), tri((0, 0), (0, 0), (0, 0)),
                             tri((31, 31), (31, 31), (31, 31))],
    "two_equal_vertices": [tri((5, 5), (5, 5), (20, 30)), tri((20, 30), (5, 5), (20, 30))],
    "single_pixel": [tri((10, 10), (12, 10), (10, 12)), tri((50, 12), (48, 18), (48, 16))],
    "no_pixel_centre": [tri((10, 10), (11, 10), (10, 11)), tri((3, 3), (4, 4), (3, 4))],
    "flat_top": [tri((0, 0), (20, 0), (10, 15)), tri((20, 2), (4, 2), (12, 9))],
    "flat_bottom": [tri((10, 0), (0, 15), (20, 15)), tri((10, 3), (22, 12), (1, 12))],
    "vertical_left_edge": [tri((0, 0), (0, 20), (15, 10)), tri((6, 2), (6, 30), (19, 29))],
    "vertical_right_edge": [tri((20, 0), (20, 20), (5, 10)), tri((25, 5), (2, 6), (25, 28))],
    "single_row": [tri((0, 10), (30, 10), (15, 11)), tri((2, 20), (28, 21), (29, 20))],
    "single_column": [tri((10, 0), (10, 30), (11, 15)), tri((16, 1), (17, 1), (16, 29))],
    "sliver_steep": [tri((10, 0), (11, 0), (11, 40)), tri((3, 2), (5, 30), (4, 30))],
    "sliver_shallow": [tri((0, 10), (50, 11), (50, 10)), tri((1, 20), (60, 21), (2, 21))],
    "sliver_diagonal": [tri((0, 0), (40, 39), (40, 40)), tri((2, 1), (44, 42), (3, 1))],
    "centres_on_edges": [tri((0, 0), (2, 2), (0, 2)), tri((0, 0), (2, 2), (2, 0)),
                         tri((4, 1), (10, 4), (4, 7)), tri((10, 4), (4, 7), (10, 10))],
    "off_left": [tri((-100, 0), (-50, 10), (-80, 40)), tri((0, 0), (0, 20), (-15, 10))],
    "off_right": [tri((64, 0), (100, 10), (70, 40)), tri((64, 5), (64, 25), (80, 15))],
    "off_top": [tri((0, -40), (30, -10), (60, -30)), tri((5, -20), (40, 0), (9, 0))],
    "off_bottom": [tri((0, 64), (30, 90), (60, 70)), tri((5, 64), (40, 64), (20, 80))],
    "off_screen_box_overlaps": [tri((-20, 10), (10, -20), (-20, -20)),
                                tri((84, 50), (50, 84), (84, 84))],
    "straddling_right_bottom": [tri((50, 50), (80, 50), (50, 80)), tri((60, 10), (70, 70), (40, 66))],
    "straddling_left_top": [tri((-30, -30), (40, 10), (10, 40)), tri((-5, 30), (20, -9), (25, 25))],
    "limits_enclose_viewport": [tri((-2048, -2048), (2047, 0), (0, 2047))],
    "limits_steepest_and_longest": [tri((-2048, -2048), (2047, -2047), (2047, 2047)),
                                    tri((-2048, 2047), (-2047, -2048), (2047, 2047))],
    "limits_full_range_values": [tri((-2048, -2048), (2047, 30), (10, 2047),
                                     z=(0, 65535, 32768),
                                     attrs=[(-32768, 32767, 0), (32767, -32768, 255),
                                            (0, 0, -16384)])],
    # two halves of the coordinate square, split by x + y = -1: one holds
    # the whole viewport, the other none of it
    "limits_half_planes": [tri((2047, 2047), (-2048, 2047), (2047, -2048)),
                           tri((-2048, -2048), (-2048, 2047), (2047, -2048))],
}

#: A small triangle, with pixels, after each degenerate case.
SENTINEL = tri((40, 40), (46, 41), (42, 47), z=(7, 8, 9), attrs=[(1, 2, 3)] * 3, tag=99)


def random_triangles(n, seed, kind, *, size=64):
    """``n`` random triangles of ``kind``: ``small`` (vertices within 8
    pixels of a point of the viewport or its border), ``large`` (vertices anywhere in it), ``thin`` (two
    vertices within 2 pixels: slivers), ``offscreen`` (partly outside),
    ``anywhere`` (the whole coordinate range). Depths and attributes over
    their full ranges, or RGB-like, or NORMAL-like, at random."""
    rng = np.random.default_rng(seed)
    tris = []
    for t in range(n):
        if kind == "small":
            c = rng.integers(-2, size + 2, 2)
            xy = c + rng.integers(-8, 9, (3, 2))
        elif kind == "large":
            xy = rng.integers(0, size + 1, (3, 2))
        elif kind == "thin":
            a, b = rng.integers(-4, size + 4, 2), rng.integers(-4, size + 4, 2)
            xy = np.stack([a, b, a + rng.integers(-2, 3, 2)])
        elif kind == "offscreen":
            xy = rng.integers(-size, 2 * size, (3, 2))
        elif kind == "anywhere":
            xy = rng.integers(-2048, 2048, (3, 2))
        else:
            raise ValueError(kind)
        xy = np.clip(xy, -2048, 2047)
        style = t % 3
        if style == 0:       # Gouraud: RGB 0..255
            attrs = rng.integers(0, 256, (3, 3))
        elif style == 1:     # Phong: NORMAL components
            attrs = rng.integers(-(1 << 14), (1 << 14) + 1, (3, 3))
        else:                # the full ATTR range
            attrs = rng.integers(-(1 << 15), 1 << 15, (3, 3))
        z = rng.integers(0, 1 << 16, 3)
        tris.append(triangle_payload([(int(x), int(y), int(zz)) for (x, y), zz in zip(xy, z)],
                                     attrs.tolist(), tag=t % 256))
    return tris


def _order(rng, a, b, c):
    """Three vertices in a random order (either orientation)."""
    vs = [a, b, c]
    rng.shuffle(vs)
    return vs


def jittered_grid(seed, *, cells=9, lo=-6, hi=70, jitter=3, size=64):
    """Triangles of a grid of ``cells`` x ``cells`` quads from ``lo`` to
    ``hi`` (beyond the viewport on every side), inner vertices moved by up
    to ``jitter`` pixels, each quad split along a random diagonal, each
    triangle's vertices in a random order. The union covers the viewport."""
    rng = np.random.default_rng(seed)
    step = (hi - lo) / cells
    pts = np.zeros((cells + 1, cells + 1, 2), np.int64)
    for i in range(cells + 1):
        for j in range(cells + 1):
            p = np.array([lo + j * step, lo + i * step])
            if 0 < i < cells and 0 < j < cells:
                p = p + rng.uniform(-jitter, jitter, 2)
            pts[i, j] = np.floor(p + 0.5)
    tris = []
    for i in range(cells):
        for j in range(cells):
            a, b, c, d = pts[i, j], pts[i, j + 1], pts[i + 1, j + 1], pts[i + 1, j]
            halves = [(a, b, c), (a, c, d)] if rng.random() < 0.5 else [(a, b, d), (b, c, d)]
            for h in halves:
                vs = _order(rng, *[tuple(int(v) for v in p) for p in h])
                z = rng.integers(0, 1 << 16, 3)
                tris.append(triangle_payload([(x, y, int(zz)) for (x, y), zz in zip(vs, z)],
                                             rng.integers(0, 256, (3, 3)).tolist(),
                                             tag=len(tris) % 256))
    return tris


def regular_grid(*, cell=6, size=64):
    """An unjittered grid: horizontal and vertical shared edges, and
    diagonals through pixel centres (the fill rule's ties)."""
    tris = []
    for y in range(-cell, size + cell, cell):
        for x in range(-cell, size + cell, cell):
            a, b, c, d = (x, y), (x + cell, y), (x + cell, y + cell), (x, y + cell)
            flip = ((x + y) // cell) % 2
            for h in ([(a, b, c), (a, c, d)] if flip else [(a, b, d), (b, c, d)]):
                tris.append(tri(*h, tag=len(tris) % 256))
    return tris


def fan(seed, *, centre=(31, 33), spokes=20, rmin=8, rmax=40):
    """Triangles around one vertex: ``spokes`` outer vertices at random
    radii and increasing random angles (a star-shaped polygon), each
    triangle (centre, p_k, p_k+1) in a random vertex order. Returns
    ``(triangles, polygon)``."""
    rng = np.random.default_rng(seed)
    # angles a little jittered about even spacing, so that each triangle
    # turns the same way about the centre, as a fan must
    step = 2 * math.pi / spokes
    angles = np.arange(spokes) * step + rng.uniform(-0.3, 0.3, spokes) * step
    radii = rng.uniform(rmin, rmax, spokes)
    poly = [(int(round(centre[0] + r * math.cos(t))), int(round(centre[1] + r * math.sin(t))))
            for r, t in zip(radii, angles)]
    for k in range(spokes):
        (ax, ay), (bx, by) = poly[k], poly[(k + 1) % spokes]
        assert (ax - centre[0]) * (by - centre[1]) - (ay - centre[1]) * (bx - centre[0]) > 0
    tris = []
    for k in range(spokes):
        vs = _order(rng, centre, poly[k], poly[(k + 1) % spokes])
        tris.append(triangle_payload([(x, y, 100 + k) for x, y in vs],
                                     rng.integers(0, 256, (3, 3)).tolist(), tag=k))
    return tris, poly


def strictly_inside(poly, x, y, *, one=1):
    """Pixel centres of integer pixels ``x``, ``y`` strictly inside the
    polygon ``poly`` (vertex units, ``one`` to a pixel; exact: doubled
    integer coordinates, winding number; centres on its boundary are not
    strictly inside)."""
    cx, cy = (2 * np.asarray(x) + 1) * one, (2 * np.asarray(y) + 1) * one
    wind = np.zeros(cx.shape, np.int64)
    on_edge = np.zeros(cx.shape, bool)
    n = len(poly)
    for k in range(n):
        (ax, ay), (bx, by) = [(2 * p[0], 2 * p[1]) for p in (poly[k], poly[(k + 1) % n])]
        cross = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        within = ((np.minimum(ax, bx) <= cx) & (cx <= np.maximum(ax, bx))
                  & (np.minimum(ay, by) <= cy) & (cy <= np.maximum(ay, by)))
        on_edge |= (cross == 0) & within
        up = (ay <= cy) & (by > cy) & (cross > 0)
        down = (ay > cy) & (by <= cy) & (cross < 0)
        wind += up.astype(np.int64) - down.astype(np.int64)
    return (wind != 0) & ~on_edge


def on_outline(poly, x, y, *, one=1):
    """Pixel centres of ``x``, ``y`` exactly on the polygon's boundary
    (vertex units, ``one`` to a pixel)."""
    cx, cy = (2 * np.asarray(x) + 1) * one, (2 * np.asarray(y) + 1) * one
    on = np.zeros(cx.shape, bool)
    n = len(poly)
    for k in range(n):
        (ax, ay), (bx, by) = [(2 * p[0], 2 * p[1]) for p in (poly[k], poly[(k + 1) % n])]
        cross = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        on |= ((cross == 0) & (np.minimum(ax, bx) <= cx) & (cx <= np.maximum(ax, bx))
               & (np.minimum(ay, by) <= cy) & (cy <= np.maximum(ay, by)))
    return on


# -- the depth unit's command hooks ------------------------------------------

def wait_idle(ctx, dut):
    async def wait():
        for _ in range(dut.cfg.size + 100):
            if not ctx.get(dut.busy):
                return
            await ctx.tick()
        raise AssertionError("depth unit still busy")
    return wait()


def clear_first(dut):
    """A ``setup`` hook: clear the buffers."""
    async def setup(ctx):
        await send(ctx, dut.cmd, DepthCommand.CLEAR.value, name="clear")
        await wait_idle(ctx, dut)
    return setup


def read_out(dut, *, stall=0.25, seed=0, clear_before=False):
    """A ``finish`` hook: (clear, if asked, then) wait until idle, and read
    the frame out with random stalls; returns ``(frame, written)``."""
    async def finish(ctx):
        await wait_idle(ctx, dut)
        if clear_before:
            await send(ctx, dut.cmd, DepthCommand.CLEAR.value, name="clear")
            await wait_idle(ctx, dut)
        written = ctx.get(dut.written)
        await send(ctx, dut.cmd, DepthCommand.READ_OUT.value, name="read out")
        frame = await receive(ctx, dut.frame, dut.cfg.size, stall=stall, seed=seed,
                              name="frame")
        await wait_idle(ctx, dut)
        return frame, written
    return finish


def check_frame(name, want, frame):
    bad = [(w, f) for w, f in zip(want, frame) if w != f]
    assert not bad, f"{name}: {len(bad)} pixels differ, first: model {bad[0][0]}, RTL {bad[0][1]}"
    assert len(frame) == len(want), f"{name}: {len(frame)} pixels read out, {len(want)} expected"


def squares(n, size=10):
    """``n`` 10 x 10 squares (``size`` x ``size``), each two triangles
    sharing the diagonal, in rows of four."""
    tris = []
    for k in range(n):
        x, y = 2 + (k % 4) * 15, 2 + (k // 4) * 15
        a, b, c, d = (x, y), (x + size, y), (x + size, y + size), (x, y + size)
        tris += [tri(a, b, c, tag=2 * k), tri(a, c, d, tag=2 * k + 1)]
    return tris
