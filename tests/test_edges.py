"""Where tiles, clipping, the AXI4-Stream top and the coordinate range meet.

- Tiled frames of scenes that clipping splits and drops, on every engine:
  the image, the depth and each polygon's mode decision are the whole
  frame's, and every polygon is traced to the scene's triangle it came
  from (:class:`hshade.sim.render.Frame`).
- ``m_axis_frame_tlast`` ends every READ_OUT of a multi-tile frame.
- The 2048 edge: no read-out pixel wraps to the frame's first columns, and
  every pixel of the largest frame is coverable at every subpixel setting
  (``formats.largest_frame_side``; a larger frame is refused in one line).
"""

import numpy as np
import pytest

from hshade.formats import MAX_SUBPIXEL_BITS, largest_frame_side
from hshade.model.scene import Lighting, Scene, SceneError
from hshade.sim.render import MODES, prepare_tiles, run_frame

from test_axis import check_top
from test_clip import big_triangle, geometry

MODE_NAMES = list(MODES)


# -- scenes at the edges ----------------------------------------------------------

def _front(xy):
    """``xy`` (3, 2) in the clockwise order the host's front faces have."""
    return big_triangle(xy, lambda c: np.zeros(3))[0]


def edge_scene(width, height, seed, *, subpixel_bits=0, count=12):
    """Random triangles over a ``width`` x ``height`` frame: a third inside
    it, a third reaching far past the coordinate range (clipping cuts them
    into pieces), a sixth wholly beyond it (clipping drops them), the rest
    across the frame's right and bottom edges."""
    rng = np.random.default_rng(seed)
    hi = 2047                       # the coordinate range's last whole pixel
    triangles = []
    for k in range(count):
        kind = k % 6
        if kind in (0, 1):          # inside the frame
            xy = rng.uniform(0, [width, height], (3, 2))
        elif kind in (2, 3):        # one vertex past the range, the others in the frame
            xy = rng.uniform(0, [width, height], (3, 2))
            xy[0] = rng.choice([-1, 1], 2) * rng.uniform(2100, 3500, 2) + [width / 2, height / 2]
        elif kind == 4:             # beyond the range on the right: dropped
            xy = rng.uniform(hi + 10, hi + 900, (3, 2)) * [1, rng.uniform(0.1, 1)]
        else:                       # across the frame's bottom-right corner
            xy = rng.uniform([width - 40, height - 40], [width + 40, height + 40], (3, 2))
        triangles.append(_front(xy))
    depth = rng.uniform(0.05, 0.95, (count, 3))
    return Scene(f"edges{seed}", (width, height), geometry(np.array(triangles), depth, seed=seed),
                 Lighting(), subpixel_bits=subpixel_bits)


def check_tiled_is_whole(scene, mode, engine, tile, **kwargs):
    """The tiled frame of ``engine`` against the model's whole frame:
    image, depth, per polygon its scene triangle and decision."""
    whole = run_frame(scene, mode, "model", tile=None)
    tiled = run_frame(scene, mode, engine, tile=tile, **kwargs)
    label = f"{scene.name} {scene.width}x{scene.height} {mode} {engine} tile {tile}"
    np.testing.assert_equal(tiled.rgb, whole.rgb, err_msg=label)
    np.testing.assert_equal(tiled.depth, whole.depth, err_msg=label)
    assert len(tiled.phong) == len(whole.phong) == len(scene.quantize()), label
    np.testing.assert_equal(tiled.source, whole.source, err_msg=label)
    for k, (t, w) in enumerate(zip(tiled.phong, whole.phong)):
        assert t is None or t == w, f"{label}: polygon {k}: Phong {t}, the whole frame's {w}"
    known = {k for k, t in enumerate(tiled.phong) if t is not None}
    sent = set(tiled.sent.tolist())
    if engine != "verilator":      # which sees a decision only on a fragment
        assert known == sent, label
    return whole, tiled


def test_edge_scenes_are_split_and_dropped():
    """The scenes below do what they are for: more polygons than the scene
    has triangles, and some triangles with none."""
    scene = edge_scene(200, 150, 1)
    q = scene.quantize()
    assert len(q) > len(scene.geometry)
    assert set(q.sources.tolist()) < set(range(len(scene.geometry)))


#: Frame sizes at the ends of their range and between, with tiles that do
#: and do not divide them.
MODEL_FRAMES = [((1, 1), (1, 1)), ((1, 2048), (1, 300)), ((2048, 3), (100, 2)),
                ((2048, 5), (2048, 5)), ((2047, 2), (64, 64)), ((1024, 7), (512, 3)),
                ((200, 150), (64, 64)), ((200, 150), (17, 9)), ((97, 61), (32, 61))]


@pytest.mark.parametrize("case", range(len(MODEL_FRAMES)))
def test_model_tiled_frames_at_the_edges(case):
    (width, height), tile = MODEL_FRAMES[case]
    bits = 2 if max(width, height) == 2048 else case % 3
    scene = edge_scene(width, height, 100 + case, subpixel_bits=bits)
    check_tiled_is_whole(scene, MODE_NAMES[case % len(MODE_NAMES)], "model", tile)


@pytest.mark.parametrize("seed", range(6))
def test_model_random_tiled_frames(seed):
    """Random frames 1..2048 a side in random tiles, random subpixel bits."""
    rng = np.random.default_rng(seed)
    bits = int(rng.integers(0, MAX_SUBPIXEL_BITS + 1))
    side = largest_frame_side(bits)
    width, height = (int(v) for v in rng.integers(1, side + 1, 2))
    height = min(height, max(1, 40_000 // width))         # a read-out of modest size
    tile = tuple(int(rng.integers(1, 2 * s + 1)) for s in (min(width, 256), min(height, 256)))
    scene = edge_scene(width, height, seed, subpixel_bits=bits)
    check_tiled_is_whole(scene, MODE_NAMES[seed % len(MODE_NAMES)], "model", tile)


@pytest.mark.parametrize("engine", ["rtl", "verilator"])
def test_engines_tiled_frames_at_the_edges(engine):
    """A frame whose clipping splits and drops triangles, in tiles that do
    not divide it, with stalls, in each cycle-accurate engine."""
    scene = edge_scene(37, 23, 7, subpixel_bits=2, count=9)
    assert len(scene.quantize()) != len(scene.geometry)
    check_tiled_is_whole(scene, "htest", engine, (16, 9), stall=0.2, seed=3)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("engine", ["rtl", "verilator"])
def test_engines_random_tiled_frames(engine, seed):
    rng = np.random.default_rng(50 + seed)
    width, height = (int(v) for v in rng.integers(1, 70, 2))
    scene = edge_scene(width, height, 50 + seed, subpixel_bits=int(rng.integers(0, 9)))
    check_tiled_is_whole(scene, MODE_NAMES[seed % len(MODE_NAMES)], engine, (16, 9),
                         stall=0.2, seed=seed)


def test_frame_source_is_the_scene_triangle():
    """A built-in scene that clipping cuts (``fill`` at 2048 wide): the
    polygons' triangles come from the scene, in order."""
    frame = run_frame("fill", "flat", "model", size=(2048, 64), tile=(512, 64),
                      subpixel_bits=2)
    assert len(frame.phong) > 1 and set(frame.source.tolist()) == {0}
    assert frame.rgb.any(axis=2).sum() == 2048 * 64 // 2


# -- tlast on every READ_OUT ----------------------------------------------------

@pytest.mark.parametrize("size,lasts", [
    (32, [511, 1023, 1535, 2047]),                      # four 16 x 16 tiles, 2 words a pixel
    ((40, 20), [511 + 512 * k for k in range(6)]),      # six, the last column and row partly out
])
def test_top_tlast_ends_every_read_out(size, lasts):
    """A frame in tiles of the top's 16 x 16 buffers: ``tlast`` on the last
    word of each tile's read-out, whatever its origin (check_top asserts it
    from the model's READ_OUTs), here stated in words."""
    _, _, grid, _, commands = prepare_tiles("sphere", "gouraud", size=size, tile=16)
    from hshade.sim.host.words import to_beats
    _, run = check_top(commands, to_beats(commands, tlast="stream"), name="axis_tiles",
                       gap=0.1, stall=0.2, frame_stall=0.2)
    assert [k for k, (_, last, _) in enumerate(run.frame_words) if last] == lasts
    assert len(grid) == len(lasts)


# -- the 2048 edge ------------------------------------------------------------------

def test_largest_frame_side_at_every_subpixel_setting():
    assert [largest_frame_side(s) for s in range(MAX_SUBPIXEL_BITS + 1)] == \
        [2047, 2047] + [2048] * (MAX_SUBPIXEL_BITS - 1)


def reaching_scene(width, height, bits):
    """One triangle over the whole frame reaching x, y = 3000, clipped to
    the coordinate range."""
    xy = _front(np.array([[-5.0, -5.0], [3000.0, -5.0], [-5.0, 3000.0]]) * 2)
    geo = geometry(xy[None], np.full((1, 3), 0.5), seed=1)
    return Scene("reach", (width, height), geo, Lighting(), subpixel_bits=bits)


@pytest.mark.parametrize("bits", range(MAX_SUBPIXEL_BITS + 1))
@pytest.mark.parametrize("wide", [True, False])
def test_every_pixel_of_the_largest_frame_is_covered(bits, wide):
    side = largest_frame_side(bits)
    size = (side, 4) if wide else (4, side)
    scene = reaching_scene(*size, bits)
    whole, tiled = check_tiled_is_whole(scene, "flat", "model", (100, 3))
    covered = whole.depth < 65535
    assert covered.all(), f"S = {bits}: {int((~covered).sum())} pixels uncovered"


@pytest.mark.parametrize("bits", [0, 1])
def test_a_frame_past_the_reach_is_refused(bits):
    for size in ((2048, 4), (4, 2048)):
        with pytest.raises(SceneError, match=r"^size \d+ x \d+ with subpixel_bits \d: a vertex "
                                             r"reaches no further than 2047(\.5)?, short of "
                                             r"pixel 2047's centre, so a side may be at most "
                                             r"2047 \(2048 needs subpixel_bits 2 or more\)$"):
            run_frame(reaching_scene(*size, bits), "flat", "model")


@pytest.mark.parametrize("bits,width", [(0, 2040), (2, 2048), (8, 2048)])
def test_read_out_past_the_frame_does_not_wrap(bits, width):
    """The issue's case: a triangle over x 0..300 of a frame 2 rows tall
    in 100 x 2 tiles, whose last tile reads out x up to 2099. Verilator
    and the model agree, and the frame is the whole frame's."""
    xy = _front(np.array([[0.0, 0.0], [300.0, 0.0], [0.0, 2.0]]))
    geo = geometry(xy[None], np.full((1, 3), 0.5), seed=2)
    scene = Scene("left", (width, 2), geo, Lighting(), subpixel_bits=bits)
    whole, tiled = check_tiled_is_whole(scene, "gouraud", "verilator", (100, 2))
    xs = [w["x"] for w in tiled.run.frames]
    assert max(xs) == 2099 and (whole.depth[:, 300:] == 65535).all()
