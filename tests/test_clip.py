"""Guard-band clipping on the host (model/clip.py, host.quantize) and the
packer's range checks: the clipper against exact cases and an independent
half-plane reference; scenes far beyond the coordinate range and across the
near and far planes, model against RTL and against the ideal's coverage;
out-of-range command fields refused, named."""

import copy
import re
from fractions import Fraction

import numpy as np
import pytest
from amaranth.hdl import signed, unsigned

from hshade.formats import NORMAL, SCREEN, SCREEN_DEPTH
from hshade.hdl.shader import COMMAND_LAYOUT
from hshade.model.clip import FORMAT_BOX, ClipBox, clip_geometry
from hshade.model.host import (Camera, Geometry, QuantizedGeometry, cull_back_faces, project,
                               quantize, signed_area)
from hshade.model.ideal import render_ideal
from hshade.model.light import LightSetup
from hshade.model.scene import BUILTIN_SCENES, Lighting, Scene, builtin_scene
from hshade.model.shader import frame_commands, triangle_command
from hshade.sim.engines.harness import pack
from hshade.sim.render import MODES, threshold_of

from test_shader import cosim_frame


Z_FAR = SCREEN_DEPTH.raw_max / SCREEN_DEPTH.one
LO, HI = SCREEN.raw_min, SCREEN.raw_max


def unit(v):
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def random_normals(rng, shape):
    """Unit normals towards the viewer (+z), spread by up to about 50 degrees."""
    return unit(rng.normal(size=shape + (3,)) * 0.4 + [0.0, 0.0, 1.0])


def geometry(xy, depth, normals=None, seed=0):
    """A Geometry from (T, 3, 2) positions and (T, 3) depths; random unit
    vertex normals unless given, the face normal their mean."""
    xy = np.asarray(xy, np.float64).reshape(-1, 3, 2)
    depth = np.asarray(depth, np.float64).reshape(-1, 3)
    if normals is None:
        normals = random_normals(np.random.default_rng(seed), xy.shape[:2])
    return Geometry(xy, depth, normals, unit(normals.sum(axis=1)))


def depth_plane(xy, d0, gx, gy):
    """Depths at ``xy`` (..., 2) of the plane d = d0 + gx x + gy y."""
    xy = np.asarray(xy, np.float64)
    return d0 + gx * xy[..., 0] + gy * xy[..., 1]


def barycentric(tri, points):
    """Weights (P, 3) of ``points`` (P, 2) in triangle ``tri`` (3, 2)."""
    a, b, c = tri
    m = np.array([b - a, c - a]).T
    w12 = np.linalg.solve(m, (points - a).T).T
    return np.column_stack([1 - w12.sum(axis=1), w12])


def check_attributes(original, clipped, source):
    """Every vertex of every piece lies on its triangle's depth plane and in
    the box; a kept vertex has its triangle's normal exactly, a made one the
    renormalized linear blend of the vertex normals at that point."""
    for piece, t in enumerate(source):
        b = barycentric(original.xy[t], clipped.xy[piece])
        scale = max(1.0, np.abs(original.depth[t]).max())
        np.testing.assert_allclose(clipped.depth[piece], b @ original.depth[t],
                                   rtol=0, atol=1e-9 * scale)
        for k in range(3):
            same = np.all(original.xy[t] == clipped.xy[piece, k], axis=1)
            if same.any():
                assert np.array_equal(clipped.normals[piece, k], original.normals[t][same][0])
            else:
                np.testing.assert_allclose(clipped.normals[piece, k],
                                           unit(b[k] @ original.normals[t]), atol=1e-9)
        assert np.array_equal(clipped.face[piece], original.face[t])
    coords = np.concatenate([clipped.xy, clipped.depth[..., None]], axis=-1)
    assert np.all(coords >= np.array(FORMAT_BOX.lo) - 1e-9)
    assert np.all(coords <= np.array(FORMAT_BOX.hi) + 1e-9)


def area(xy):
    return np.abs(signed_area(np.asarray(xy).reshape(-1, 3, 2))).sum() / 2


def shoelace(points):
    """The exact area of a polygon given by its vertices in order."""
    pts = [(Fraction(x), Fraction(y)) for x, y in points]
    return abs(sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in zip(pts, pts[1:] + pts[:1]))) / 2


# -- the clipper, case by case ----------------------------------------------

def test_inside_is_unchanged():
    """Triangles inside the box, some touching its faces, come back as they
    are, in their order."""
    rng = np.random.default_rng(1)
    xy = rng.uniform(LO, HI, (50, 3, 2))
    xy[0] = [[LO, LO], [HI, LO], [LO, HI]]
    depth = rng.uniform(0, Z_FAR, (50, 3))
    depth[1] = [0.0, Z_FAR, 0.5]
    geo = geometry(xy, depth)
    clipped, source = clip_geometry(geo)
    assert list(source) == list(range(50))
    for name in ("xy", "depth", "normals", "face"):
        assert np.array_equal(getattr(clipped, name), getattr(geo, name)), name


@pytest.mark.parametrize("name", list(BUILTIN_SCENES))
def test_builtin_scenes_are_not_clipped(name):
    """The built-in scenes fit at the largest viewport: their command
    streams, and the cycle counts measured from them, are the unclipped
    ones."""
    geo = builtin_scene(name, 1024).geometry
    clipped, source = clip_geometry(geo)
    assert list(source) == list(range(len(geo)))
    q = quantize(geo)
    assert np.array_equal(q.xy, np.floor(geo.xy + 0.5))
    assert np.array_equal(q.z, SCREEN_DEPTH.quantize(np.clip(geo.depth, 0.0, Z_FAR)))


def test_crossing_one_plane():
    """Cut at x = 2047 half-way along two edges: the quad A, (2047, 0),
    (2047, 500), C in two triangles, depth and normals at the midpoints."""
    xy = np.array([[0.0, 0.0], [4094.0, 0.0], [0.0, 1000.0]])
    depth = np.array([0.2, 0.6, 0.4])
    geo = geometry(xy, depth)
    n = geo.normals[0]
    clipped, source = clip_geometry(geo)
    assert list(source) == [0, 0]
    np.testing.assert_array_equal(clipped.xy, [[[0, 0], [2047, 0], [2047, 500]],
                                               [[0, 0], [2047, 500], [0, 1000]]])
    np.testing.assert_allclose(clipped.depth, [[0.2, 0.4, 0.5], [0.2, 0.5, 0.4]], atol=1e-15)
    np.testing.assert_allclose(clipped.normals[0], [n[0], unit(n[0] + n[1]), unit(n[1] + n[2])],
                               atol=1e-15)
    np.testing.assert_array_equal(clipped.normals[1, 2], n[2])
    assert area(clipped.xy) == (1000 + 500) / 2 * 2047


def test_crossing_two_planes():
    """A wide triangle cut at both x planes: a pentagon."""
    xy = [[-6144, 0], [6142, 0], [-1, 2000]]
    geo = geometry(xy, [0.5, 0.5, 0.5])
    clipped, source = clip_geometry(geo)
    y_right = Fraction(2000 * (6142 - 2047), 6143)     # on B -> C
    y_left = Fraction(2000 * (6144 - 2048), 6143)      # on A -> C
    want = shoelace([(-2048, 0), (2047, 0), (2047, y_right), (-1, 2000), (-2048, y_left)])
    assert len(clipped) == 3 and set(source) == {0}
    assert abs(area(clipped.xy) - float(want)) < 1e-6
    assert set(clipped.xy[:, :, 0].ravel()) >= {-2048.0, 2047.0}
    check_attributes(geo, clipped, source)


def test_box_corner_inside_the_triangle():
    """The corner (2047, 2047) is inside the triangle: it becomes a vertex,
    made by the y plane on the edge that the x plane made."""
    xy = np.array([[1000.0, 1000.0], [6000.0, 1500.0], [1500.0, 6000.0]])
    geo = geometry(xy, depth_plane(xy, 0.1, 1e-4, 5e-5))
    clipped, source = clip_geometry(geo)
    vertices = {tuple(v) for v in clipped.xy.reshape(-1, 2)}
    assert (2047.0, 2047.0) in vertices
    cut = Fraction(1000) + Fraction(500 * 1047, 5000)       # where both long edges leave
    want = shoelace([(1000, 1000), (2047, cut), (2047, 2047), (cut, 2047)])
    assert abs(area(clipped.xy) - float(want)) < 1e-6
    check_attributes(geo, clipped, source)
    corner = clipped.depth[clipped.xy[..., 0] + clipped.xy[..., 1] == 4094]
    np.testing.assert_allclose(corner, 0.1 + 2047 * 1.5e-4, atol=1e-12)


@pytest.mark.parametrize("xy, depth", [
    ([[3000, 0], [4000, 10], [3500, 900]], [0.5, 0.5, 0.5]),            # beyond x = 2047
    ([[0, -5000], [10, -3000], [-900, -4000]], [0.5, 0.5, 0.5]),        # above y = -2048
    ([[2000, 2100], [2100, 2000], [2200, 2200]], [0.5, 0.5, 0.5]),      # past the corner only
    ([[0, 0], [100, 0], [0, 100]], [-0.1, -0.5, -0.01]),               # behind the near plane
    ([[0, 0], [100, 0], [0, 100]], [1.0, 1.5, 1.2]),                   # beyond the far plane
    ([[-3000, 0], [3000, 0], [5000, 0]], [0.5, 0.5, 0.5]),              # zero area, crossing
])
def test_outside_is_dropped(xy, depth):
    """Nothing of it is inside, though for the corner case no single plane
    has all three vertices outside; and a zero-area piece is dropped."""
    inside = [[10, 10], [20, 10], [10, 20]]
    geo = geometry([inside, xy, inside], [[0.5] * 3, depth, [0.5] * 3])
    clipped, source = clip_geometry(geo)
    assert list(source) == [0, 2]
    assert np.array_equal(clipped.xy, geo.xy[[0, 2]])


def test_near_plane():
    """Depth (x - 500) / 1000: the part at x >= 500 is kept, and the cut runs
    along x = 500."""
    xy = np.array([[0.0, 0.0], [1000.0, 0.0], [0.0, 1000.0]])
    geo = geometry(xy, depth_plane(xy, -0.5, 1e-3, 0.0))
    clipped, source = clip_geometry(geo)
    assert len(clipped) == 1
    assert sorted(map(tuple, np.round(clipped.xy[0], 9))) == [(500, 0), (500, 500), (1000, 0)]
    assert np.count_nonzero(clipped.depth == 0.0) == 2
    assert abs(area(clipped.xy) - 500 * 500 / 2) < 1e-6
    check_attributes(geo, clipped, source)


def test_far_plane():
    """Depth 0.25 + x / 800: cut where it reaches the largest depth, at
    x = 800 (Z_FAR - 0.25): the quad (0, 0), (x, 0), (x, 1000 - x), (0, 1000)."""
    xy = np.array([[0.0, 0.0], [1000.0, 0.0], [0.0, 1000.0]])
    geo = geometry(xy, depth_plane(xy, 0.25, 1 / 800, 0.0))
    clipped, source = clip_geometry(geo)
    x_far = 800 * (Z_FAR - 0.25)
    assert len(clipped) == 2
    assert np.all(clipped.xy[..., 0] <= x_far + 1e-9)
    far = clipped.depth == Z_FAR
    np.testing.assert_allclose(np.unique(clipped.xy[far][:, 1]), [0, 1000 - x_far], atol=1e-9)
    want = (1000 * 1000 - (1000 - x_far) ** 2) / 2
    assert abs(area(clipped.xy) - want) < 1e-6
    check_attributes(geo, clipped, source)


# -- the clipper against an independent reference ---------------------------

def half_planes(tri, depth):
    """The region kept of a triangle as half-planes a x + b y + c >= 0 with
    unit (a, b): its edges (inward), the x and y planes, and the depth planes
    through its depth's gradient. None if the region is empty at once (a
    constant depth outside the range)."""
    orient = np.sign(signed_area(tri[None])[0])
    lines = []
    for k in range(3):
        p, q = tri[k], tri[(k + 1) % 3]
        a, b = -(q[1] - p[1]), q[0] - p[0]
        lines.append((-orient * a, -orient * b, orient * (a * p[0] + b * p[1])))
    lo, hi = FORMAT_BOX.lo, FORMAT_BOX.hi
    lines += [(1, 0, -lo[0]), (-1, 0, hi[0]), (0, 1, -lo[1]), (0, -1, hi[1])]
    gx, gy, g0 = np.linalg.solve(np.column_stack([tri, np.ones(3)]), depth)
    if np.hypot(gx, gy) < 1e-12:
        if not 0 <= g0 <= hi[2]:
            return None
    else:
        lines += [(gx, gy, g0), (-gx, -gy, hi[2] - g0)]
    return [(a / np.hypot(a, b), b / np.hypot(a, b), c / np.hypot(a, b)) for a, b, c in lines]


def half_plane_area(lines, tol=1e-6):
    """Area of the intersection of half-planes, by vertex enumeration."""
    points = []
    for i, (a1, b1, c1) in enumerate(lines):
        for a2, b2, c2 in lines[i + 1:]:
            det = a1 * b2 - a2 * b1
            if abs(det) < 1e-12:
                continue
            p = np.array([(b1 * c2 - b2 * c1) / det, (a2 * c1 - a1 * c2) / det])
            if all(a * p[0] + b * p[1] + c >= -tol for a, b, c in lines):
                points.append(p)
    if len(points) < 3:
        return 0.0
    points = np.array(points)
    centre = points.mean(axis=0)
    order = np.argsort(np.arctan2(*(points - centre).T[::-1]))
    p = points[order]
    return abs(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])) / 2


def reference_triangles(count, seed):
    """Triangles of every size about the box, some across its faces and
    corners, with depths across the near and far planes."""
    rng = np.random.default_rng(seed)
    centre = rng.uniform(-3000, 3000, (count, 1, 2))
    size = rng.choice([50.0, 1000.0, 4000.0, 12000.0], (count, 1, 1))
    xy = centre + rng.uniform(-1, 1, (count, 3, 2)) * size
    depth = rng.uniform(-0.6, 1.6, (count, 3))
    depth[: count // 4] = rng.uniform(0.0, 1.0, (count // 4, 3))
    return geometry(xy, depth, seed=seed)


def test_pieces_cover_the_part_inside():
    """For 400 random triangles: the pieces' area is that of the triangle's
    part inside the box, found by vertex enumeration of its half-planes; and
    of random points, away from every edge, those in that part are in
    exactly one piece, the others in none."""
    geo = reference_triangles(400, seed=3)
    clipped, source = clip_geometry(geo)
    rng = np.random.default_rng(4)
    clipped_any = 0
    for t in range(len(geo)):
        lines = half_planes(geo.xy[t], geo.depth[t])
        pieces = clipped.xy[source == t]
        want = half_plane_area(lines) if lines is not None else 0.0
        assert abs(area(pieces) - want) <= 1e-6 * max(1.0, want), t
        clipped_any += len(pieces) != 1 or not np.array_equal(pieces[0], geo.xy[t])
        lo, hi = geo.xy[t].min(axis=0), geo.xy[t].max(axis=0)
        points = rng.uniform(lo, hi, (200, 2))
        if lines is None:
            continue
        margin = np.min([a * points[:, 0] + b * points[:, 1] + c for a, b, c in lines], axis=0)
        inside = margin > 1e-6
        hits = np.zeros(len(points), int)
        near_edge = np.abs(margin) <= 1e-6
        for piece in pieces:
            edges = half_planes(piece, np.full(3, 0.5))[:3]
            dist = np.min([a * points[:, 0] + b * points[:, 1] + c for a, b, c in edges], axis=0)
            hits += dist > 1e-6
            near_edge |= np.abs(dist) <= 1e-6
        assert np.array_equal(hits[~near_edge], inside[~near_edge].astype(int)), t
    assert clipped_any > 200
    check_attributes(geo, clipped, source)


def test_pieces_keep_their_place():
    """Pieces come where their triangle was, and keep its orientation."""
    geo = reference_triangles(200, seed=5)
    clipped, source = clip_geometry(geo)
    assert np.all(np.diff(source) >= 0)
    assert np.all(np.sign(signed_area(clipped.xy)) == np.sign(signed_area(geo.xy))[source])


def test_rounded_clip_fits_the_formats():
    """After the host's rounding every field of every command fits: the half
    pixel of margin covers the ulps of the blended coordinates."""
    q = quantize(reference_triangles(400, seed=6))
    assert q.xy.min() >= LO and q.xy.max() <= HI
    assert q.z.min() >= 0 and q.z.max() <= SCREEN_DEPTH.raw_max
    assert len(q.geometry) == len(q)
    commands = frame_commands(q, 1, LightSetup.from_lighting(Lighting(), threshold=0.9))
    for c in commands:
        pack(COMMAND_LAYOUT, c)


# -- whole frames: model, RTL and the ideal -----------------------------------

def frame_of(scene, mode):
    setup = LightSetup.from_lighting(scene.lighting, threshold=threshold_of(scene.lighting))
    quantized = quantize(scene.geometry)
    return quantized, frame_commands(quantized, MODES[mode], setup)


def check_coverage(scene, quantized, model, mode):
    """The pixels the rasterizer covered are those the ideal renderer covers
    (exact edge functions, top-left rule) with the same rounded clipped
    triangles; the written ones are those less than the far depth, the clear
    value."""
    covered = np.zeros((scene.size, scene.size), bool)
    for f in model.fragments:
        covered[f["y"], f["x"]] = True
    _, ideal, _ = render_ideal(scene, quantized, mode, threshold=threshold_of(scene.lighting))
    assert np.array_equal(covered, ideal)
    nearest = np.full(covered.shape, SCREEN_DEPTH.raw_max)
    for f in model.fragments:
        nearest[f["y"], f["x"]] = min(nearest[f["y"], f["x"]], f["z"])
    assert np.array_equal(model.buffers.depth < SCREEN_DEPTH.raw_max,
                          nearest < SCREEN_DEPTH.raw_max)
    return covered


def unclipped_commands(geometry, mode):
    """The commands of ``geometry`` rounded without the clip."""
    q = QuantizedGeometry(xy=np.floor(geometry.xy + 0.5).astype(np.int64),
                          z=SCREEN_DEPTH.quantize(geometry.depth),
                          normals=NORMAL.quantize(geometry.normals),
                          face=NORMAL.quantize(geometry.face))
    return frame_commands(q, MODES[mode], LightSetup.from_lighting(Lighting(), threshold=0.9))


def test_sphere_far_beyond_the_coordinate_range():
    """A sphere 4096 pixels across, its right edge in a 64 x 64 viewport
    (the vertices reach x = -4055 and y = 2079): clipped, the model, the
    Amaranth simulation and Verilator agree fragment for fragment, and on
    the ideal's coverage. Unclipped, the packer refuses it."""
    import trimesh
    geo = cull_back_faces(project(trimesh.creation.icosphere(subdivisions=3), Camera(fill=64.0),
                                  64))
    geo.xy = geo.xy + [-2040.0, 0.0]
    scene = Scene("big_sphere", 64, geo, Lighting())
    assert geo.xy.min() < LO - 1000 and geo.xy.max() > HI + 10
    with pytest.raises(ValueError, match=r"vertex \d: [xy] = -?\d+ is outside the screen range"):
        unclipped_commands(geo, "htest")
    quantized, commands = frame_of(scene, "htest")
    assert len(quantized) < len(geo)           # most of the sphere is outside the range
    model, _ = cosim_frame(commands, name="clip_big_sphere", stall=0.2, seed=11)
    covered = check_coverage(scene, quantized, model, "htest")
    assert covered.sum() > 2000 and not covered.all()


def big_triangle(corners, depth_of):
    """A front-facing (clockwise on screen) triangle and its depths."""
    corners = np.array(corners, np.float64)
    if signed_area(corners[None])[0] < 0:
        corners = corners[[0, 2, 1]]
    return corners, depth_of(corners)


def test_near_and_far_planes_in_the_viewport():
    """Two triangles far beyond the coordinate range and across both depth
    planes, each cut in the viewport: one by the near plane along
    x + y = 64 (depth (x + y - 64) / 128), one by the far plane along
    y = 24. Model, Amaranth and Verilator agree; the coverage is the
    ideal's, and the cuts are where the planes are."""
    near = big_triangle([[-3000, -2500], [5200, -600], [-900, 5400]],
                        lambda c: depth_plane(c, -0.5, 1 / 128, 1 / 128))
    far = big_triangle([[-2600, -3000], [4800, -2000], [0, 6000]],
                       lambda c: depth_plane(c, Z_FAR - 24 / 256, 0.0, 1 / 256))
    xy = np.array([near[0], far[0]])
    depth = np.array([near[1], far[1]])
    geo = geometry(xy, depth, seed=9)
    scene = Scene("near_far", 64, geo, Lighting())
    assert depth.min() < -40 and depth.max() > 20
    quantized, commands = frame_of(scene, "phong")
    _, source = clip_geometry(geo)
    model, _ = cosim_frame(commands, name="clip_near_far", stall=0.2, seed=12)
    check_coverage(scene, quantized, model, "phong")
    y, x = np.mgrid[0:64, 0:64]
    for t, must, must_not in [(0, x + y >= 64, x + y <= 62), (1, y < 24, y >= 24)]:
        polys = set(np.flatnonzero(source == t))
        got = np.zeros((64, 64), bool)
        for f in model.fragments:
            if f["poly"] in polys:
                got[f["y"], f["x"]] = True
        assert got[must].all() and not got[must_not].any(), t
    # the near triangle is in front wherever both are
    visible = model.buffers.depth < SCREEN_DEPTH.raw_max
    assert visible[(x + y >= 64) | (y < 24)].all() and not visible[(x + y <= 62) & (y >= 24)].any()


def test_sphere_filling_four_viewports_at_1024():
    """The scene of the report, a sphere at fill 4.0 at 1024 x 1024, reaches
    x = 2559: unclipped the packer refuses it; clipped, every command packs,
    and the pieces still cover the whole viewport, as the sphere does (the x
    and y planes lie outside it)."""
    import trimesh
    geo = cull_back_faces(project(trimesh.creation.icosphere(subdivisions=2), Camera(fill=4.0),
                                  1024))
    assert geo.xy.max() > HI + 500
    with pytest.raises(ValueError, match=r"vertex \d: x = \d+ is outside the screen range"):
        unclipped_commands(geo, "gouraud")
    quantized, commands = frame_of(Scene("sphere_fill4", 1024, geo, Lighting()), "gouraud")
    assert len(quantized) < len(geo)
    for c in commands:
        pack(COMMAND_LAYOUT, c)
    viewport = ClipBox(lo=(0.0, 0.0, 0.0), hi=(1024.0, 1024.0, Z_FAR))
    for g in (geo, quantized.geometry):
        assert abs(area(clip_geometry(g, viewport)[0].xy) - 1024 * 1024) < 1e-6


# -- the packer refuses what does not fit -------------------------------------

def good_triangle():
    return (np.array([[0, 0], [10, 0], [0, 10]]), np.array([0, 100, 65535]),
            np.full((3, 3), NORMAL.one // 2), np.array([0, 0, NORMAL.one]))


@pytest.mark.parametrize("field, vertex, value, message", [
    ("x", 1, 2100, "vertex 1: x = 2100 is outside the screen range -2048..2047"),
    ("x", 0, -2049, "vertex 0: x = -2049 is outside the screen range -2048..2047"),
    ("y", 2, 2048, "vertex 2: y = 2048 is outside the screen range -2048..2047"),
    ("z", 1, 65536, "vertex 1: z = 65536 is outside the depth range 0..65535"),
    ("z", 0, -1, "vertex 0: z = -1 is outside the depth range 0..65535"),
    ("normal", 2, 32768, "vertex 2: normal y = 32768 is outside the normal range -32768..32767"),
    ("face", None, -32769, "face normal y = -32769 is outside the normal range -32768..32767"),
])
def test_triangle_command_refuses(field, vertex, value, message):
    xy, z, normals, face = good_triangle()
    triangle_command(xy, z, normals, face, 1)
    if field in ("x", "y"):
        xy[vertex, "xy".index(field)] = value
    elif field == "z":
        z[vertex] = value
    elif field == "normal":
        normals[vertex, 1] = value
    else:
        face[1] = value
    with pytest.raises(ValueError, match=f"^triangle(: | ){re.escape(message)}$"):
        triangle_command(xy, z, normals, face, 1)


@pytest.mark.parametrize("mode", [5, 7, -1])
def test_commands_refuse_a_number_that_is_no_mode(mode):
    """Modes 5 to 7 fit the 3-bit field (the module shades them as
    Gouraud), but neither command builder sends them."""
    xy, z, normals, face = good_triangle()
    message = f"mode {mode} is not a mode; the modes are 0 (flat), 1 (gouraud), 2 (phong), "
    with pytest.raises(ValueError, match="^triangle: " + re.escape(message)):
        triangle_command(xy, z, normals, face, mode)
    q = QuantizedGeometry(xy=np.array([xy, xy]), z=np.array([z, z]),
                          normals=np.array([normals, normals]), face=np.array([face, face]))
    with pytest.raises(ValueError, match="^triangle 1: " + re.escape(message)):
        frame_commands(q, np.array([1, mode]), LightSetup.from_lighting(Lighting(), threshold=0.9))


def test_frame_commands_names_the_triangle():
    xy, z, normals, face = good_triangle()
    q = QuantizedGeometry(xy=np.array([xy, xy + [2040, 0]]), z=np.array([z, z]),
                          normals=np.array([normals, normals]), face=np.array([face, face]))
    with pytest.raises(ValueError, match=r"^triangle 1 vertex 1: x = 2050 is outside"):
        frame_commands(q, 1, LightSetup.from_lighting(Lighting(), threshold=0.9))


def test_pack_refuses_what_does_not_fit():
    assert pack(signed(12), -2048) == 0x800 and pack(signed(12), 2047) == 0x7FF
    assert pack(unsigned(16), 65535) == 0xFFFF
    for shape, value in [(signed(12), 2048), (signed(12), -2049), (unsigned(16), -1),
                         (unsigned(16), 65536)]:
        with pytest.raises(ValueError, match=f"^value = {value} does not fit"):
            pack(shape, value)
    xy, z, normals, face = good_triangle()
    command = triangle_command(xy, z, normals, face, 1)
    for path, value in [("v[1].x", 2100), ("v[2].y", -2049), ("v[0].z", 70000),
                        ("v[2].normal[0]", 40000), ("face[2]", -40000), ("mode", 8)]:
        bad = {"op": 1, "body": {"triangle": _replaced(command["body"]["triangle"], path, value)}}
        with pytest.raises(ValueError, match="^" + re.escape(f"body.triangle.{path} = {value} "
                                                             f"does not fit")):
            pack(COMMAND_LAYOUT, bad)


def _replaced(payload, path, value):
    """A deep copy of ``payload`` with the field at ``path`` (``v[1].x``) set
    to ``value``."""
    payload = copy.deepcopy(payload)
    keys = [int(k) if k.isdigit() else k for k in re.findall(r"\w+", path)]
    target = payload
    for key in keys[:-1]:
        target = target[key]
    target[keys[-1]] = value
    return payload
