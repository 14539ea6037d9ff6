"""The host's side of tiled frames (model/tiles.py, sim/render.py): the tile
grid, binning triangles to tiles, the tiled command stream, assembling the
read-outs, and the model's tiled frame against its whole frame at once."""

import time

import numpy as np
import pytest

from hshade.model.host import project
from hshade.model.host import QuantizedGeometry, quantize
from hshade.model.light import LightSetup
from hshade.model.scene import builtin_scene, load_scene
from hshade.model.shader import OP_CLEAR, OP_CONFIG, OP_READ_OUT, OP_TRIANGLE, shade_geometry
from hshade.formats import ShaderConfig
from hshade.model.tiles import (TileGrid, assemble, bin_triangles, sent_triangles,
                                tiled_commands)
from hshade.sim.render import MODES, _polygon_numbers, prepare_tiles, run_frame


def _bins(grid, *triangles, exact=True):
    """The bins of hand-made triangles, as lists of Python ints."""
    return [b.tolist() for b in bin_triangles(np.array(triangles), grid, exact=exact)]


def _tiles_of(bins, triangle):
    return [k for k, b in enumerate(bins) if triangle in b]


# -- the grid -------------------------------------------------------------------

def test_grid_covers_the_frame_in_raster_order():
    grid = TileGrid(200, 150, 64, 64)
    assert (grid.columns, grid.rows, len(grid)) == (4, 3, 12)
    assert grid.origins[:5] == [(0, 0), (64, 0), (128, 0), (192, 0), (0, 64)]
    assert grid.origins[-1] == (192, 128)          # reaches beyond the frame: 256 x 192
    assert len(TileGrid(64, 64, 64, 64)) == 1 and len(TileGrid(65, 64, 64, 64)) == 2
    assert TileGrid(2048, 2048, 1, 2048).columns == 2048


@pytest.mark.parametrize("kwargs,error,message", [
    ({"width": 0, "height": 8}, ValueError, "width must be from 1 to 2048, not 0"),
    ({"width": 8, "height": 2049}, ValueError, "height must be from 1 to 2048, not 2049"),
    ({"width": 8, "height": 8, "tile_width": 0}, ValueError, "tile_width must be from 1"),
    ({"width": 8, "height": 8, "tile_height": 4096}, ValueError, "not 4096"),
    ({"width": 8.0, "height": 8}, TypeError, "width must be an integer, not 8.0"),
    ({"width": True, "height": 8}, TypeError, "not True"),
])
def test_grid_refuses_bad_sides(kwargs, error, message):
    with pytest.raises(error, match=message):
        TileGrid(**kwargs)


# -- binning ----------------------------------------------------------------------

GRID = TileGrid(100, 70, 32, 32)        # 4 x 3 tiles; the last column and row partly outside


def test_a_triangle_inside_one_tile():
    assert _tiles_of(_bins(GRID, [(2, 2), (20, 3), (5, 25)]), 0) == [0]


def test_a_triangle_across_a_tile_edge():
    # columns 20..39: tiles 0 and 1 of the first row
    assert _tiles_of(_bins(GRID, [(20, 2), (40, 2), (20, 20)]), 0) == [0, 1]


def test_the_bounding_box_is_of_pixel_centres():
    """A pixel's centre is at x + 0.5: a triangle whose right edge is at x =
    32 covers columns up to 31, tile 0 alone; one reaching x = 33 covers
    column 32, of tile 1."""
    assert _tiles_of(_bins(GRID, [(20, 2), (32, 2), (20, 20)]), 0) == [0]
    assert _tiles_of(_bins(GRID, [(20, 2), (33, 2), (20, 20)]), 0) == [0, 1]


def test_a_triangle_across_a_corner():
    # a box of columns and rows 28..35 holds the corner of tiles 0, 1, 4, 5
    assert _tiles_of(_bins(GRID, [(28, 28), (36, 28), (32, 36)]), 0) == [0, 1, 4, 5]


def test_a_triangle_over_many_tiles():
    """Half of the frame, the diagonal from (100, 0) to (0, 70): its box is
    every tile, the exact test drops the tiles wholly beyond the diagonal."""
    big = [(0, 0), (100, 0), (0, 70)]
    assert _tiles_of(_bins(GRID, big, exact=False), 0) == list(range(12))
    # the tiles with a pixel centre of the frame on the near side of the
    # diagonal, 70 x + 100 y < 7000 (no centre lies on it)
    py, px = np.mgrid[0:70, 0:100] + 0.5
    near = 70 * px + 100 * py < 7000
    want = sorted({int(y // 32 * 4 + x // 32) for y, x in zip(py[near], px[near])})
    assert want == [0, 1, 2, 3, 4, 5, 8]
    assert _tiles_of(_bins(GRID, big), 0) == want


def test_a_frame_not_a_multiple_of_the_tile():
    """The last column of tiles starts at x = 96 and the frame ends at 100:
    a triangle in the frame's last columns is in that tile; one beyond the
    frame's edge, in the tile's pixels outside it, is in no tile."""
    bins = _bins(GRID, [(97, 40), (100, 40), (97, 50)], [(101, 40), (120, 40), (101, 50)],
                 [(60, 71), (90, 71), (60, 90)])
    assert _tiles_of(bins, 0) == [7]
    assert _tiles_of(bins, 1) == [] and _tiles_of(bins, 2) == []


def test_triangles_off_every_tile():
    """Beyond the frame's edges, and a point (a box of no pixel centre); a
    triangle of no area with a box is kept, as one that draws nothing."""
    bins = _bins(GRID, [(-50, -50), (-1, -50), (-50, -1)], [(200, 10), (300, 10), (200, 60)],
                 [(10, -2048), (2047, -2048), (10, -1)], [(5, 5), (5, 5), (5, 5)],
                 [(5, 5), (20, 20), (10, 10)])
    assert all(b in ([], [4]) for b in bins) and _tiles_of(bins, 4) == [0]


def test_order_is_kept_within_a_tile():
    """Many triangles in shuffled places: each tile's list ascends, the
    frame's order (the depth test keeps the first of equal depths)."""
    rng = np.random.default_rng(7)
    xy = rng.integers(-20, 120, size=(500, 3, 2))
    for b in bin_triangles(xy, GRID):
        assert np.all(np.diff(b) > 0)


def test_no_triangle_is_lost_on_random_triangles():
    """Random triangles, big and small, partly off the frame: every
    fragment the whole-frame model draws inside the frame has its triangle
    in its tile's bin, and the exact test only drops what the box test has."""
    rng = np.random.default_rng(20)
    count = 300
    centre = rng.integers(-40, 140, size=(count, 1, 2))
    spread = rng.choice([3, 12, 60], size=(count, 1, 1))
    xy = centre + rng.integers(-1, 2, size=(count, 3, 2)) * rng.integers(0, 1 + spread,
                                                                        size=(count, 3, 2))
    grid = TileGrid(100, 70, 17, 9)
    exact, boxed = bin_triangles(xy, grid), bin_triangles(xy, grid, exact=False)
    assert all(set(e) <= set(b) for e, b in zip(exact, boxed))
    _assert_fragments_binned(xy, grid, exact)


def _assert_fragments_binned(xy, grid, bins):
    count = len(xy)
    quantized = QuantizedGeometry(xy=xy, z=np.zeros((count, 3), np.int64),
                                  normals=np.zeros((count, 3, 3), np.int64),
                                  face=np.zeros((count, 3), np.int64))
    setup = LightSetup.from_lighting(builtin_scene("fill").lighting)
    run = shade_geometry(quantized, MODES["flat"], setup,
                         ShaderConfig(width=grid.width, height=grid.height))
    f = run.fragment_arrays
    assert len(f) > 1000
    tile = (f.y // grid.tile_height) * grid.columns + f.x // grid.tile_width
    have = {(k, int(t)) for k, b in enumerate(bins) for t in b}
    missing = set(zip(tile.tolist(), f.poly.tolist())) - have
    assert not missing, f"tile, triangle pairs not binned: {sorted(missing)[:5]}"


@pytest.mark.parametrize("tile", [(64, 64), (32, 48), (17, 9)])
@pytest.mark.parametrize("name", ["sphere", "torus", "fill", "square10"])
def test_no_triangle_of_a_scene_is_lost(name, tile):
    scene, _, grid, _, _ = prepare_tiles(name, "flat", size=(200, 150), tile=tile)
    quantized = quantize(scene.geometry)
    _assert_fragments_binned(quantized.xy, grid, bin_triangles(quantized.xy, grid))


def test_binning_is_fast():
    """10,240 triangles on 100 tiles of 64 x 64 in well under a second."""
    scene = load_scene("scenes/icosphere5.toml")
    xy = quantize(scene.geometry).xy
    grid = TileGrid(scene.width, scene.height, 64, 64)
    assert len(xy) > 10_000 and len(grid) == 100
    start = time.perf_counter()
    bins = bin_triangles(xy, grid)
    assert time.perf_counter() - start < 0.5
    assert len(xy) <= sum(map(len, bins)) < 1.5 * len(xy)


# -- the command stream and the read-out ------------------------------------------

def test_tiled_commands():
    scene, setup, grid, sent, commands = prepare_tiles("sphere", "phong", size=(100, 70),
                                                       tile=(64, 64))
    ops = [c["op"] for c in commands]
    assert ops[0] == OP_CONFIG and ops.count(OP_CONFIG) == 1
    assert ops.count(OP_CLEAR) == ops.count(OP_READ_OUT) == len(grid) == 4
    clears = [c["body"]["clear"] for c in commands if c["op"] == OP_CLEAR]
    assert [(c["x"], c["y"]) for c in clears] == grid.origins
    assert ops.count(OP_TRIANGLE) == len(sent)
    assert all(c["body"] == {"read_out": {"clear": 1}} for c in commands if c["op"] == OP_READ_OUT)
    # each tile: CLEAR, its triangles in order, READ_OUT
    quantized = quantize(scene.geometry)
    bins = bin_triangles(quantized.xy, grid)
    whole = tiled_commands(quantized, MODES["phong"], setup, grid, bins=bins)
    assert whole == commands
    triangles = [c for c in commands if c["op"] == OP_TRIANGLE]
    first = [(v["x"], v["y"]) for v in triangles[0]["body"]["triangle"]["v"]]
    assert first == [tuple(p) for p in quantized.xy[bins[0][0]].tolist()]
    np.testing.assert_equal(sent, np.concatenate(bins))
    with pytest.raises(ValueError, match="bins has 3 tiles, the grid 4"):
        tiled_commands(quantized, MODES["phong"], setup, grid, bins=bins[:3])


def test_assemble_drops_what_is_beyond_the_frame():
    grid = TileGrid(3, 2, 2, 2)
    words = [[{"x": ox + x, "y": oy + y, "z": 10 * (ox + x) + oy + y, "rgb": [ox + x, oy + y, 7]}
              for y in range(2) for x in range(2)] for ox, oy in grid.origins]
    rgb, depth = assemble(words, grid)
    assert rgb.shape == (2, 3, 3) and depth.shape == (2, 3)
    np.testing.assert_equal(depth, [[0, 10, 20], [1, 11, 21]])
    np.testing.assert_equal(rgb[1, 2], [2, 1, 7])
    flat = [w for tile in words for w in tile]
    np.testing.assert_equal(assemble(flat, grid)[0], rgb)
    with pytest.raises(ValueError, match=r"no word for pixel \(2, 0\) of the 3 x 2 frame"):
        assemble(words[:1], grid)


def test_polygon_numbers_count_on_past_the_wrap():
    ids = [0, 0, 5, 65535, 3, 3, 65534, 1]
    assert _polygon_numbers(ids).tolist() == [0, 0, 5, 65535, 65539, 65539, 131070, 131073]
    assert _polygon_numbers([]).tolist() == []


def test_sent_triangles():
    assert sent_triangles([np.array([0, 2]), np.zeros(0, np.int64), np.array([2])]).tolist() \
        == [0, 2, 2]
    assert sent_triangles([]).dtype == np.int64


# -- the model's tiled frame equals its whole frame -------------------------------

@pytest.mark.parametrize("mode", list(MODES))
@pytest.mark.parametrize("tile", [(64, 64), (32, 48)])
@pytest.mark.parametrize("name", ["sphere", "torus"])
def test_tiled_frame_equals_the_whole_frame(name, tile, mode):
    """Every pixel of the 200 x 150 frame, and every fragment inside it (its
    triangle, place, depth, colour and depth-test result)."""
    scene = builtin_scene(name, (200, 150))
    whole = run_frame(scene, mode, "model", tile=None)
    tiled = run_frame(scene, mode, "model", tile=tile)
    np.testing.assert_equal(tiled.rgb, whole.rgb)
    np.testing.assert_equal(tiled.depth, whole.depth)
    assert tiled.tiles == TileGrid(200, 150, *tile) and whole.tiles is None
    assert tiled.rgb.max() > 100
    # per triangle, the same decision, wherever the triangle was sent
    assert all(t is None or t == w for t, w in zip(tiled.phong, whole.phong))
    assert all(t is not None for t in (tiled.phong[i] for i in set(tiled.sent.tolist())))

    def key(frag, triangle):
        return (triangle, frag["x"], frag["y"], frag["z"], tuple(frag["rgb"]), frag["passed"],
                frag["phong"])
    numbers = _polygon_numbers([f["poly"] for f in tiled.fragments])
    inside = [key(f, int(tiled.sent[n])) for f, n in zip(tiled.fragments, numbers)
              if f["x"] < 200 and f["y"] < 150]
    assert sorted(inside) == sorted(key(f, f["poly"]) for f in whole.fragments)


def test_the_whole_frame_is_the_model_engines_only():
    with pytest.raises(ValueError, match="tile=None .* the rtl engine renders a frame in tiles"):
        run_frame("fill", "flat", "rtl", size=16, tile=None)
    with pytest.raises(TypeError, match="tile must be"):
        run_frame("fill", "flat", "model", size=16, tile="64")


def test_one_tile_is_the_frame_of_before():
    """A frame that fits the module's tile is one CLEAR at (0, 0), its
    triangles in the frame's order and one READ_OUT."""
    tiled = run_frame("square10", "gouraud", "model", size=64)
    whole = run_frame("square10", "gouraud", "model", size=64, tile=None)
    np.testing.assert_equal(tiled.rgb, whole.rgb)
    assert tiled.fragments == whole.fragments and tiled.sent.tolist() == list(range(32))


# -- frames that are not square ----------------------------------------------------

def test_a_square_frame_is_the_same_given_either_way():
    for name in ("sphere", "square10", "fill"):
        a, b = builtin_scene(name, 96), builtin_scene(name, (96, 96))
        np.testing.assert_equal(a.geometry.xy, b.geometry.xy)
        assert (b.width, b.height, b.size) == (96, 96, 96)


def test_a_mesh_fits_the_shorter_side_centred():
    import trimesh
    from hshade.model.host import Camera
    mesh = trimesh.creation.icosphere(subdivisions=3)
    for width, height in ((200, 150), (150, 200)):
        xy = project(mesh, Camera(fill=0.9), (width, height)).xy.reshape(-1, 2)
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        np.testing.assert_allclose((lo + hi) / 2, (width / 2, height / 2), atol=1e-9)
        np.testing.assert_allclose(hi - lo, 0.9 * 150, rtol=0.01)


def test_a_non_square_scene_has_no_single_size():
    scene = builtin_scene("fill", (40, 30))
    assert (scene.width, scene.height) == (40, 30)
    assert scene.geometry.xy.tolist() == [[[0, 0], [40, 0], [0, 30]]]
    with pytest.raises(AttributeError, match="is 40 x 30, not square"):
        scene.size
    with pytest.raises(ValueError, match="built for 40 x 30, not size 40"):
        run_frame(scene, "flat", "model", size=40)


def test_a_scene_file_gives_width_and_height(tmp_path):
    path = tmp_path / "wide.toml"
    path.write_text('primitive = "cube"\nsize = [120, 48]\n')
    scene = load_scene(str(path))
    assert (scene.width, scene.height) == (120, 48)
    assert load_scene(str(path), size=(64, 80)).height == 80
