"""The shading module end to end: whole scenes in every mode, RTL against the
model, fragments and final buffers, with random stalls on the fragment
output; and 300 random triangles in random modes."""

import numpy as np
import pytest
from amaranth.hdl import ResetInserter, Signal, Value
from amaranth.sim import Simulator

from hshade.hdl.shader import ShadingModule
from hshade.model.shader import (ShaderParams, shade, triangle_command, OP_CONFIG, OP_READ_OUT,
                                 OP_CLEAR)
from hshade.formats import NORMAL, SCREEN_DEPTH
from hshade.sim.harness import CosimMismatch, pack, unpack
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


@pytest.mark.parametrize("reset_after, jam", [(1, 0), (137, 0), (300, 0), (300, 400)])
def test_reset_mid_frame(reset_after, jam):
    """A reset in the middle of a frame drops everything in flight: a frame
    sent after it comes out exactly as the model draws it alone. The reset
    leaves the depth and colour buffers as they are (memories), so that frame
    starts with a CLEAR."""
    size = 32
    _, _, before = prepare("sphere", "phong", size)
    _, _, after = prepare("cube", "gouraud", size)
    after = [{"op": OP_CLEAR, "body": {}}] + after + [{"op": OP_READ_OUT, "body": {}}]
    model = shade(after, ShaderParams(width=size, height=size))
    dut = ShadingModule(width=size, height=size)
    rst = Signal()
    sim = Simulator(ResetInserter(rst)(dut))
    sim.add_clock(1e-6)
    cmd_payload, frag_payload = Value.cast(dut.cmd.payload), Value.cast(dut.frag.payload)
    frag_shape, frame_shape = dut.frag.payload.shape(), dut.frame.payload.shape()
    fragments, frames = [], []

    async def feed(ctx, commands, *, stop_after_fragments=None, jam=0):
        """Offer ``commands``, take fragments (every third cycle stalled) and
        frame words; until ``stop_after_fragments`` have come out and then
        ``jam`` more cycles with the fragment output stalled (so that every
        step fills up), or until all is done."""
        raws = [pack(dut.cmd.payload.shape(), c) for c in commands]
        sent, out, cycle, jammed = 0, 0, 0, None
        while cycle < 200_000:
            offer = sent < len(raws)
            ctx.set(dut.cmd.valid, offer)
            if offer:
                ctx.set(cmd_payload, raws[sent])
            if jammed is not None and cycle - jammed >= jam:
                return
            ready = cycle % 3 != 0 and jammed is None
            ctx.set(dut.frag.ready, ready)
            f_valid, w_valid = ctx.get(dut.frag.valid), ctx.get(dut.frame.valid)
            if not offer and not f_valid and not w_valid and not ctx.get(dut.status.busy):
                return
            if f_valid and ready:
                out += 1
                if stop_after_fragments is None:
                    fragments.append(unpack(frag_shape, ctx.get(frag_payload)))
                elif out == stop_after_fragments:
                    jammed = cycle
            if w_valid and stop_after_fragments is None:
                frames.append(unpack(frame_shape, ctx.get(Value.cast(dut.frame.payload))))
            if offer and ctx.get(dut.cmd.ready):
                sent += 1
            await ctx.tick()
            cycle += 1
        raise AssertionError("timeout")

    async def bench(ctx):
        ctx.set(dut.frame.ready, 1)
        await feed(ctx, before, stop_after_fragments=reset_after, jam=jam)
        ctx.set(dut.cmd.valid, 0)
        ctx.set(rst, 1)
        await ctx.tick()         # one cycle, the strictest: a longer reset
        ctx.set(rst, 0)          # lets stale state drain from reset inputs
        assert not ctx.get(dut.status.busy)
        await feed(ctx, after)

    sim.add_testbench(bench)
    sim.run()
    assert len(fragments) == len(model.fragments)
    for k, (want, got) in enumerate(zip(model.fragments, fragments)):
        assert want == got, f"fragment {k} after the reset: RTL {got}, model {want}"
    assert frames == [w for frame in model.frames for w in frame]
