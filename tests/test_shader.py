"""The shading module end to end: whole scenes in every mode, RTL against the
model, fragments and final buffers, with random stalls on the fragment
output; and 300 random triangles in random modes."""

import re

import numpy as np
import pytest

from hshade.hdl.shader import ShadingModule
from hshade.model.shader import (ShaderParams, shade, triangle_command, OP_CONFIG, OP_READ_OUT,
                                 OP_CLEAR)
from hshade.formats import NORMAL, SCREEN_DEPTH
from hshade.sim.harness import CosimMismatch
from hshade.sim.render import prepare, MODES
from hshade.sim.shader_sim import ResetPoint, run_shader
from hshade.sim.verilator_shader import run_verilated_shader


def check_run(name, model, run):
    """``run`` (a ShaderRun) against ``model`` (the model's result for the same
    commands): fragments (order, x, y, z, rgb, passed, polygon), the read-out
    buffers, the Phong decisions and the status counters."""
    for k, (want, got) in enumerate(zip(model.fragments, run.fragments)):
        if want != got:
            raise CosimMismatch(f"{name}: fragment {k} (polygon {want['poly']}, cycle "
                                f"{run.frag_cycles[k]}): RTL {got}, model {want}")
    assert len(run.fragments) == len(model.fragments), name
    assert run.frames == [w for frame in model.frames for w in frame], \
        f"{name}: the read-out buffers differ"
    assert run.phong == model.phong, f"{name}: Phong decisions differ"
    status = run.status
    assert status["polygons"] == model.polygons
    assert status["phong_polygons"] == model.phong_polygons
    assert status["fragments"] == model.written


def cosim_frame(commands, *, name, stall=0.2, seed=0, size=64):
    """Run ``commands`` + READ_OUT through model and RTL; compare them
    (:func:`check_run`), and the RTL with the Verilator engine."""
    commands = commands + [{"op": OP_READ_OUT, "body": {}}]
    model = shade(commands, ShaderParams(width=size, height=size))
    dut = ShadingModule(width=size, height=size)
    run = run_shader(dut, commands, stall=stall, seed=seed, name=name,
                     n_fragments=len(model.fragments))
    check_run(name, model, run)
    # the generated Verilog under Verilator, with the same stalls: the same
    # fragments, buffers, counters, and every event on the same cycle
    fast = run_verilated_shader(commands, width=size, height=size, stall=stall, seed=seed)
    for field in ("fragments", "frag_cycles", "cmd_cycles", "frames", "status", "cycles"):
        assert getattr(fast, field) == getattr(run, field), f"{name}: Verilator's {field} differ"
    return model, run


@pytest.mark.parametrize("mode", list(MODES))
@pytest.mark.parametrize("scene", ["square10", "fill", "sphere", "cube"])
def test_scene(scene, mode):
    _, _, commands = prepare(scene, mode)
    model, _ = cosim_frame(commands, name=f"{scene}_{mode}", seed=hash((scene, mode)) % 1000)
    assert len(model.fragments) > 1000


def random_triangles(count, seed, size=64):
    """Small, large, thin and partly off-screen triangles, overlapping, in
    random modes."""
    rng = np.random.default_rng(seed)
    commands = []
    for t in range(count):
        kind = rng.integers(4)
        centre = rng.integers(-8, size + 8, 2)
        spread = (4, 24, 40, 12)[kind]
        xy = centre + rng.integers(-spread, spread + 1, (3, 2))
        if kind == 3:                      # thin: nearly collinear
            xy[2] = xy[0] + (xy[1] - xy[0]) // 2 + rng.integers(-1, 2, 2)
        z = rng.integers(0, SCREEN_DEPTH.raw_max, 3)
        n = rng.normal(size=(3, 3)) + [0.3, 0.4, 1.0]
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        f = n.sum(axis=0)
        f /= np.linalg.norm(f)
        commands.append(triangle_command(xy, z, NORMAL.quantize(n), NORMAL.quantize(f),
                                         rng.integers(4)))
    return commands


def test_random_triangles():
    _, setup, _ = prepare("sphere", "htest")
    config = {"op": OP_CONFIG, "body": {"config": setup.port_value()}}
    commands = [config] + random_triangles(300, seed=7)
    model, run = cosim_frame(commands, name="random300", stall=0.3, seed=3)
    assert 0 < model.phong_polygons < model.polygons


def test_config_and_clear_between_triangles():
    """A CONFIG and a CLEAR wait for the triangles before them."""
    _, _, first = prepare("square10", "gouraud")
    _, _, second = prepare("square10", "phong")
    commands = first[:10] + [{"op": OP_CLEAR, "body": {}}] + second[:1] + first[1:6]
    cosim_frame(commands, name="config_clear", stall=0.1)


@pytest.mark.parametrize("reset_after, jam", [(1, 0), (137, 0), (300, 0), (300, 400)])
def test_reset_mid_frame(reset_after, jam):
    """A reset in the middle of a frame drops everything in flight: a frame
    sent after it comes out exactly as the model draws it alone. The reset
    (one cycle) comes once ``reset_after`` fragments of the first frame have
    come out and the fragment output has then been stalled ``jam`` cycles
    (so that every step fills up). It leaves the depth and colour buffers as
    they are (memories), so the frame after it starts with a CLEAR."""
    size = 32
    _, _, before = prepare("sphere", "phong", size)
    _, _, after = prepare("cube", "gouraud", size)
    after = [{"op": OP_CLEAR, "body": {}}] + after + [{"op": OP_READ_OUT, "body": {}}]
    model = shade(after, ShaderParams(width=size, height=size))
    name = f"reset_{reset_after}_{jam}"
    run = run_shader(ShadingModule(width=size, height=size), before, stall=0.33, seed=7,
                     name=name, n_fragments=len(model.fragments),
                     reset=ResetPoint(reset_after, jam, after))
    check_run(name, model, run)


def test_reset_point_never_reached():
    """A reset point past the end of the first command list is an error, not
    a run without a reset."""
    size = 16
    _, _, commands = prepare("square10", "flat", size)
    with pytest.raises(CosimMismatch, match="never reached"):
        run_shader(ShadingModule(width=size, height=size), commands,
                   reset=ResetPoint(fragments=10**6))


@pytest.mark.parametrize("kwargs, message", [
    ({"fragments": -1}, "fragments must be a whole number >= 0, not -1"),
    ({"fragments": 2.5}, "fragments must be a whole number >= 0, not 2.5"),
    ({"fragments": True}, "fragments must be a whole number >= 0, not True"),
    ({"fragments": 3, "jam": -4}, "jam must be a whole number >= 0, not -4"),
    ({"fragments": 3, "jam": "5"}, "jam must be a whole number >= 0, not '5'"),
])
def test_reset_point_validation(kwargs, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        ResetPoint(**kwargs)
