"""The frame model on arrays (``shade``, ``shade_geometry``) against the
per-triangle reference (``shade(..., reference=True)``: set-up, walk and
depth test one triangle and one fragment dict at a time): the same
fragments, buffers, read-out frames and counters on every built-in scene in
every mode, and on random command streams with the edge cases named."""

import numpy as np
import pytest

from hshade.formats import NORMAL, SCREEN, SCREEN_DEPTH
from hshade.model.host import QuantizedGeometry, quantize
from hshade.model.light import LightSetup, setup_set
from hshade.model.scene import BUILTIN_SCENES, Lighting
from hshade.model.shader import (OP_CLEAR, OP_CONFIG, OP_READ_OUT, POLY_ID_WIDTH, ShadeRun,
                                 _shade_arrays, _triangle_fields, frame_commands, shade,
                                 shade_geometry, triangle_command)
from hshade.formats import ShaderConfig
from hshade.model.depth import DepthBuffers
from hshade.sim.render import MODES, prepare


def assert_same_runs(fast, ref, label):
    """Every output of two :class:`ShadeRun`: fragments in order, the
    buffers, the read-out frames, the Phong decisions and the counters."""
    assert len(fast.fragments) == len(ref.fragments), label
    for k, (got, want) in enumerate(zip(fast.fragments, ref.fragments)):
        assert got == want, f"{label}: fragment {k}: fast {got}, reference {want}"
    np.testing.assert_equal(fast.buffers.depth, ref.buffers.depth, err_msg=label)
    np.testing.assert_equal(fast.buffers.rgb, ref.buffers.rgb, err_msg=label)
    assert fast.frames == ref.frames, label
    assert fast.phong == ref.phong, label
    assert (fast.polygons, fast.phong_polygons, fast.written) == (
        ref.polygons, ref.phong_polygons, ref.written), label


@pytest.mark.parametrize("mode", list(MODES))
@pytest.mark.parametrize("name", list(BUILTIN_SCENES))
def test_builtin_scenes(name, mode):
    scene, setup, commands = prepare(name, mode, 64)
    commands = commands + [{"op": OP_READ_OUT, "body": {}}]
    ref = shade(commands, scene, reference=True)
    assert_same_runs(shade(commands, scene), ref, f"{name} {mode}")
    geo = shade_geometry(quantize(scene.geometry), MODES[mode], setup, scene, read_out=True)
    assert_same_runs(geo, ref, f"{name} {mode} shade_geometry")
    assert len(ref.fragments) > 0


@pytest.mark.slow
@pytest.mark.parametrize("mode", list(MODES))
@pytest.mark.parametrize("name", list(BUILTIN_SCENES))
def test_builtin_scenes_at_256(name, mode):
    scene, _, commands = prepare(name, mode, 256)
    assert_same_runs(shade(commands, scene), shade(commands, scene, reference=True),
                     f"{name} {mode} 256")


def random_triangles(rng, count, size):
    """``count`` triangles with the edge cases among them: off the viewport,
    at the coordinate and depth limits, zero area, one pixel, a horizontal
    edge, vertices shared, zero and extreme normals."""
    xy = rng.integers(-size // 2, size + size // 2, (count, 3, 2))
    z = rng.integers(SCREEN_DEPTH.raw_min, SCREEN_DEPTH.raw_max + 1, (count, 3))
    normals = rng.integers(NORMAL.raw_min, NORMAL.raw_max + 1, (count, 3, 3))
    face = rng.integers(NORMAL.raw_min, NORMAL.raw_max + 1, (count, 3))
    k = iter(rng.permutation(count))
    xy[next(k)] = [[SCREEN.raw_min, SCREEN.raw_min], [SCREEN.raw_max, 0], [0, SCREEN.raw_max]]
    xy[next(k)] = [[SCREEN.raw_max, SCREEN.raw_max], [SCREEN.raw_min, 3], [5, SCREEN.raw_min]]
    xy[next(k)] = [[3, 3], [3, 3], [3, 3]]                    # a point
    xy[next(k)] = [[0, 5], [10, 5], [20, 5]]                  # a line
    xy[next(k)] = [[4, 4], [5, 4], [4, 5]]                    # one pixel at most
    xy[next(k)] = [[0, 0], [size, 0], [0, size]]              # half the viewport, top edge
    xy[next(k)] = [[-50, -50], [-10, -50], [-50, -10]]        # off the viewport
    xy[next(k)] = [[size + 1, 0], [size + 40, 0], [size + 1, 9]]
    t = next(k)
    xy[t], z[t] = [[2, 2], [size - 2, 9], [7, size - 3]], [SCREEN_DEPTH.raw_min] * 3
    t = next(k)
    xy[t], z[t] = [[1, 1], [size - 1, 3], [9, size - 1]], [SCREEN_DEPTH.raw_max] * 3
    normals[next(k)] = 0
    normals[next(k)] = NORMAL.raw_max
    normals[next(k)] = NORMAL.raw_min
    face[next(k)] = 0
    # a copy of an earlier triangle: equal depths, the first one stays
    a, b = next(k), next(k)
    xy[b], z[b] = xy[a], z[a]
    return QuantizedGeometry(xy=xy, z=z, normals=normals, face=face)


@pytest.mark.parametrize("seed", range(6))
def test_random_streams(seed):
    """A stream of CONFIGs (the light unit's edge-case set-ups among them),
    runs of random triangles in random modes, CLEARs and READ_OUTs."""
    rng = np.random.default_rng(seed)
    size = int(rng.choice([16, 33, 64]))
    setups = setup_set(count=4, seed=seed)
    commands = []
    for _ in range(4):
        setup = setups[int(rng.integers(len(setups)))]
        q = random_triangles(rng, int(rng.integers(20, 60)), size)
        frame = frame_commands(q, rng.integers(0, 4, len(q)), setup,
                               clear=bool(rng.integers(2)), read_out=bool(rng.integers(2)))
        if rng.integers(2):          # a CONFIG between triangles
            cut = int(rng.integers(2, len(frame)))
            other = setups[int(rng.integers(len(setups)))]
            frame.insert(cut, {"op": OP_CONFIG, "body": {"config": other.port_value()}})
        commands += frame
    commands.append({"op": OP_READ_OUT, "body": {}})
    params = ShaderConfig(width=size, height=size, normalize=bool(seed % 2))
    assert_same_runs(shade(commands, params), shade(commands, params, reference=True),
                     f"seed {seed}")


def test_geometry_equals_commands_with_modes_per_triangle():
    rng = np.random.default_rng(7)
    q = random_triangles(rng, 80, 64)
    setup = LightSetup.from_lighting(Lighting(), threshold=0.8)
    modes = rng.integers(0, 4, len(q))
    commands = frame_commands(q, modes, setup, clear=True, read_out=True)
    assert_same_runs(shade_geometry(q, modes, setup, clear=True, read_out=True),
                     shade(commands, reference=True), "modes per triangle")


def test_polygon_numbers_wrap():
    """The polygon tag counts modulo 2^16 in both paths."""
    rng = np.random.default_rng(8)
    q = random_triangles(rng, 40, 32)
    setup = LightSetup.from_lighting(Lighting(), threshold=0.5)
    tris = [c["body"]["triangle"] for c in frame_commands(q, 2, setup)[1:]]
    params = ShaderConfig(width=32, height=32)
    first = (1 << POLY_ID_WIDTH) - 15
    runs = []
    for reference in (False, True):
        run = ShadeRun(buffers=DepthBuffers(params.depth))
        if reference:
            from hshade.model.shader import _shade_reference
            _shade_reference(tris, first, setup, params, run)
        else:
            _shade_arrays(*_triangle_fields(tris), first, setup, params, run)
        runs.append(run)
    assert_same_runs(*runs, "wrap")
    polys = {f["poly"] for f in runs[0].fragments}
    assert polys & {0, 1, 2} and max(polys) < 1 << POLY_ID_WIDTH


def test_empty_and_out_of_range():
    setup = LightSetup.from_lighting(Lighting(), threshold=0.5)
    empty = QuantizedGeometry(xy=np.zeros((0, 3, 2), int), z=np.zeros((0, 3), int),
                              normals=np.zeros((0, 3, 3), int), face=np.zeros((0, 3), int))
    run = shade_geometry(empty, 1, setup)
    assert run.fragments == [] and run.polygons == 0 and len(run.fragment_arrays) == 0
    assert shade([{"op": OP_CONFIG, "body": {"config": setup.port_value()}},
                  {"op": OP_CLEAR, "body": {}}]).fragments == []
    # triangles without a fragment, in every mode (Phong among them)
    off = QuantizedGeometry(xy=np.array([[[-50, -50], [-10, -50], [-50, -10]]] * 2),
                            z=np.ones((2, 3), int), normals=np.full((2, 3, 3), 100),
                            face=np.full((2, 3), 100))
    for mode in MODES.values():
        run = shade_geometry(off, mode, setup)
        assert_same_runs(run, shade(frame_commands(off, mode, setup), reference=True),
                         f"off the viewport, mode {mode}")
        assert run.fragments == [] and run.polygons == 2
    q = random_triangles(np.random.default_rng(9), 20, 64)
    q.xy[5, 1, 0] = SCREEN.raw_max + 1
    with pytest.raises(ValueError, match=r"^triangle 5 vertex 1: x = "):
        shade_geometry(q, 1, setup)
    with pytest.raises(ValueError, match=r"^triangle 5 vertex 1: x = "):
        frame_commands(q, 1, setup)
    with pytest.raises(ValueError, match=r"^triangle 5 vertex 1: x = "):
        triangle_command(q.xy[5], q.z[5], q.normals[5], q.face[5], 1, index=5)
