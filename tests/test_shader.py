"""The shading module end to end: whole scenes in every mode, RTL against the
model, fragments and final buffers, with random stalls on the fragment
output; and 300 random triangles in random modes."""

import numpy as np
import pytest

from hshade.hdl.shader import ShadingModule
from hshade.model.shader import (ShaderParams, shade, triangle_command, OP_CONFIG, OP_READ_OUT,
                                 OP_CLEAR)
from hshade.formats import NORMAL, SCREEN_DEPTH
from hshade.sim.harness import CosimMismatch
from hshade.sim.render import prepare, MODES
from hshade.sim.shader_sim import run_shader
from hshade.sim.verilator_shader import run_verilated_shader


def cosim_frame(commands, *, name, stall=0.2, seed=0, size=64):
    """Run ``commands`` + READ_OUT through model and RTL; compare fragments
    (order, x, y, z, rgb, passed, polygon) and the read-out buffers."""
    commands = commands + [{"op": OP_READ_OUT, "body": {}}]
    model = shade(commands, ShaderParams(width=size, height=size))
    dut = ShadingModule(width=size, height=size)
    run = run_shader(dut, commands, stall=stall, seed=seed, name=name,
                     n_fragments=len(model.fragments))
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
