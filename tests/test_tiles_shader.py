"""Tiled frames through the whole module: every pixel equal to the frame
drawn at once.

The RTL draws a frame tile by tile (a CLEAR with the tile's origin, the
triangles, a READ_OUT per tile); the model draws the same frame in one
viewport of the frame's size, the reference. Their pixels must be equal,
all of them: triangles across tile edges and corners, one covering every
tile, a frame that is not a multiple of the tile (tiles partly outside
it, whose outside pixels are dropped), triangles off every tile, the four
modes mixed, random stalls on both outputs. The RTL's tiled run is also
checked fragment by fragment against the model's tiled run, and the
Verilator engine event by event against the Amaranth simulator.
"""

import numpy as np
import pytest

from hshade.formats import NORMAL, SCREEN_DEPTH
from hshade.model.shader import OP_CONFIG, OP_READ_OUT, shade, triangle_command
from hshade.formats import ShaderConfig
from hshade.model.tiles import TileGrid, clear_command
from hshade.sim.render import prepare

from test_shader import assert_same_runs, check_run, run_engine


def tiled_commands(config, triangles, frame, tile):
    """CONFIG, then per tile of the grid its CLEAR at the origin, every
    triangle (not binned: most miss the tile) and a READ_OUT that keeps the
    buffers (the host's stream, :func:`hshade.model.tiles.tiled_commands`,
    bins and clears behind its read-outs)."""
    return _per_tile(config, triangles, TileGrid(*frame, *tile).origins)


def _per_tile(config, triangles, origins):
    commands = [config]
    for origin in origins:
        commands += [clear_command(origin)] + triangles + [{"op": OP_READ_OUT, "body": {}}]
    return commands


def pixels_of(words, frame):
    """{(x, y): (z, rgb)} of the read-out words inside ``frame``."""
    return {(w["x"], w["y"]): (w["z"], tuple(w["rgb"])) for w in words
            if w["x"] < frame[0] and w["y"] < frame[1]}


def whole_frame(config, triangles, frame):
    """The reference: the frame in one viewport of its size."""
    run = shade([config] + triangles + [{"op": OP_READ_OUT, "body": {}}],
                ShaderConfig(width=frame[0], height=frame[1]))
    return pixels_of(run.frames[0], frame)


def mixed_triangles(count, seed, frame):
    """Triangles in random modes: small ones on tile corners, large ones
    across several tiles, one over the whole frame, and some off it."""
    rng = np.random.default_rng(seed)
    w, h = frame
    spots = [rng.integers(-6, (w + 6, h + 6), 2) for _ in range(count)]
    spreads = rng.choice([3, 10, 30], count)
    xys = [c + rng.integers(-s, s + 1, (3, 2)) for c, s in zip(spots, spreads)]
    xys.append(np.array([[-40, -30], [3 * w, -5], [-10, 3 * h]]))          # every tile
    xys.append(np.array([[w + 5, 2], [w + 30, 9], [w + 9, h]]))             # right of it
    xys.append(np.array([[-900, -800], [-700, -820], [-800, -600]]))        # far off
    commands = []
    for xy in xys:
        z = rng.integers(0, SCREEN_DEPTH.raw_max, 3)
        n = rng.normal(size=(3, 3)) + [0.3, 0.4, 1.0]
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        f = n.sum(axis=0) / np.linalg.norm(n.sum(axis=0))
        commands.append(triangle_command(np.clip(xy, -2048, 2047), z, NORMAL.quantize(n),
                                         NORMAL.quantize(f), rng.integers(4)))
    return commands


def config_command():
    _, setup, _ = prepare("sphere", "htest")
    return {"op": OP_CONFIG, "body": {"config": setup.port_value()}}


def check_tiled(engine, triangles, frame, tile, *, name, stall=0.2, frame_stall=0.2, seed=0):
    """The tiled run of ``engine`` against the model's tiled run (every
    fragment, word and counter) and its frame against the whole frame."""
    config = config_command()
    commands = tiled_commands(config, triangles, frame, tile)
    model = shade(commands, ShaderConfig(width=tile[0], height=tile[1]))
    run = run_engine(engine, commands, size=None, width=tile[0], height=tile[1], name=name,
                     stall=stall, frame_stall=frame_stall, seed=seed)
    check_run(name, model, run, decisions=engine == "amaranth")
    got, want = pixels_of(run.frames, frame), whole_frame(config, triangles, frame)
    assert len(got) == frame[0] * frame[1]
    differ = [p for p in want if got[p] != want[p]]
    assert not differ, f"{name}: {len(differ)} pixels differ from the whole frame, first " \
                       f"{differ[0]}: tiled {got[differ[0]]}, whole {want[differ[0]]}"
    return model, run


def test_rtl_tiles_equal_the_whole_frame():
    """The Amaranth simulator: 40 x 28 in 16 x 16 tiles (3 x 2, the last
    column and row partly outside), then the Verilator engine the same."""
    frame, tile = (40, 28), (16, 16)
    triangles = mixed_triangles(24, 1, frame)
    _, run = check_tiled("amaranth", triangles, frame, tile, name="tiles_40x28", seed=5)
    fast = run_engine("verilator", tiled_commands(config_command(), triangles, frame, tile),
                      size=None, width=16, height=16, stall=0.2, frame_stall=0.2, seed=5)
    assert_same_runs("tiles_40x28", fast, run)


@pytest.mark.parametrize("frame,tile", [((300, 200), (64, 64)),
                                        pytest.param((250, 130), (32, 48), marks=pytest.mark.slow)])
def test_verilator_tiles_equal_the_whole_frame(frame, tile):
    check_tiled("verilator", mixed_triangles(300, 2, frame), frame, tile,
                name=f"tiles_{frame[0]}x{frame[1]}", seed=6)


def test_origin_far_in_the_frame():
    """Tiles at the far corner of the 2048 x 2048 frame, triangles reaching
    in from the other end of the coordinate range."""
    frame, tile = (2048, 2048), (32, 32)
    config = config_command()
    triangles = mixed_triangles(10, 3, (64, 64))
    for t in triangles:
        for v in t["body"]["triangle"]["v"]:
            v["x"], v["y"] = min(v["x"] + 1990, 2047), min(v["y"] + 1990, 2047)
    triangles.append(triangle_command(np.array([[-2048, -2048], [2047, -2048], [2047, 2040]]),
                                      [10, 20, 30], np.full((3, 3), 9000), [9000] * 3, 3))
    commands = _per_tile(config, triangles, [(2016, 2016), (1984, 2016), (2016, 1984)])
    model = shade(commands, ShaderConfig(width=32, height=32))
    run = run_engine("verilator", commands, size=None, width=32, height=32, stall=0.1, seed=8)
    check_run("far_tiles", model, run, decisions=False)
    whole = shade([config] + triangles + [{"op": OP_READ_OUT, "body": {}}],
                  ShaderConfig(width=frame[0], height=frame[1]))
    want = {(w["x"], w["y"]): (w["z"], tuple(w["rgb"])) for w in whole.frames[0]
            if w["x"] >= 1984 and w["y"] >= 1984}
    got = pixels_of(run.frames, frame)
    assert {p: got[p] for p in want if p in got} == {p: want[p] for p in want if p in got}
    assert len([p for p in want if p in got]) == 3 * 32 * 32


@pytest.mark.slow
@pytest.mark.parametrize("scene", ["sphere", "torus", "scenes/icosphere5.toml"])
@pytest.mark.parametrize("mode", ["flat", "gouraud", "phong", "htest"])
def test_640x480_tiled_verilator_is_the_whole_frame(scene, mode):
    """The README's claim: at 640 x 480 in the module's 64 x 64 tiles, the
    Verilator engine's frame is the model's whole frame, every pixel."""
    import pathlib
    from hshade.sim.render import run_frame
    spec = str(pathlib.Path(__file__).parent.parent / scene) if scene.endswith(".toml") else scene
    tiled = run_frame(spec, mode, "verilator", size=(640, 480))
    whole = run_frame(spec, mode, "model", size=(640, 480), tile=None)
    np.testing.assert_array_equal(tiled.rgb, whole.rgb)
    np.testing.assert_array_equal(tiled.depth, whole.depth)
