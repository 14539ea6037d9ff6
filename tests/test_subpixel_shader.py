"""The whole module with subpixel vertices (``subpixel_bits``): the RTL
through the Amaranth simulator and the Verilator engine against the model,
on the CI scenes with their vertices moved to fractions of a pixel and on
random fractional triangles in every mode, with random stalls; and the
cycles, which subpixel bits do not change."""

import numpy as np
import pytest

from hshade.formats import NORMAL, SCREEN_DEPTH, screen_format
from hshade.hdl.shader import ShadingModule
from hshade.model.shader import OP_CONFIG, OP_READ_OUT, OP_TRIANGLE, shade, triangle_command
from hshade.formats import ShaderConfig
from hshade.sim.render import prepare
from hshade.sim.engines.shader_sim import run_shader
from hshade.sim.engines.verilator_shader import run_verilated_shader

from test_shader import assert_same_runs, check_run

SIZE = 64


def moved(commands, bits, *, jitter=True):
    """``commands`` with every vertex in vertex units of ``bits`` subpixel
    bits: scaled by 2^bits and, with ``jitter``, moved by a fraction of a
    pixel that is a function of the vertex's position alone, so a vertex
    shared by two triangles moves once and a closed mesh stays closed."""
    one = 1 << bits
    screen = screen_format(bits)

    def move(v):
        x, y = int(v["x"]), int(v["y"])
        d = ((x * 7919 + y * 104729) % one - one // 2, (x * 6151 + y * 3571) % one - one // 2)
        d = d if jitter else (0, 0)
        return {**v, "x": min(max(x * one + d[0], screen.raw_min), screen.raw_max),
                "y": min(max(y * one + d[1], screen.raw_min), screen.raw_max)}
    out = []
    for c in commands:
        if c["op"] == OP_TRIANGLE:
            tri = c["body"]["triangle"]
            tri = {**tri, "v": [move(v) for v in tri["v"]]}
            c = {"op": OP_TRIANGLE, "body": {"triangle": tri}}
        out.append(c)
    return out


def random_fractional(count, seed, bits, size=SIZE):
    """Small, large, thin and partly off-screen triangles at fractional
    positions, overlapping, in random modes."""
    rng = np.random.default_rng(seed)
    one = 1 << bits
    commands = []
    for _ in range(count):
        kind = rng.integers(4)
        centre = rng.integers(-8 * one, (size + 8) * one, 2)
        spread = (4, 24, 40, 12)[kind] * one
        xy = centre + rng.integers(-spread, spread + 1, (3, 2))
        if kind == 3:                      # thin: under a pixel across
            xy[2] = xy[0] + (xy[1] - xy[0]) // 2 + rng.integers(-one // 2, one // 2 + 1, 2)
        z = rng.integers(0, SCREEN_DEPTH.raw_max, 3)
        n = rng.normal(size=(3, 3)) + [0.3, 0.4, 1.0]
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        f = n.sum(axis=0) / np.linalg.norm(n.sum(axis=0))
        commands.append(triangle_command(xy, z, NORMAL.quantize(n), NORMAL.quantize(f),
                                         rng.integers(4), screen=screen_format(bits)))
    return commands


def config_command():
    _, setup, _ = prepare("sphere", "htest")
    return {"op": OP_CONFIG, "body": {"config": setup.port_value()}}


def cosim(commands, bits, *, name, stall=0.2, seed=0, verilator=True):
    """``commands`` + READ_OUT through the model and the Amaranth simulator
    (compared, :func:`check_run`), and through Verilator (the same run,
    event for event)."""
    commands = commands + [{"op": OP_READ_OUT, "body": {}}]
    model = shade(commands, ShaderConfig(width=SIZE, height=SIZE, subpixel_bits=bits))
    dut = ShadingModule(width=SIZE, height=SIZE, subpixel_bits=bits)
    run = run_shader(dut, commands, n_fragments=len(model.fragments), stall=stall, seed=seed,
                     name=name)
    check_run(name, model, run)
    if verilator:
        fast = run_verilated_shader(commands, width=SIZE, height=SIZE, subpixel_bits=bits,
                                    stall=stall, seed=seed)
        assert_same_runs(name, fast, run)
    return model, run


@pytest.mark.parametrize("scene,mode", [pytest.param("sphere", "phong", marks=pytest.mark.slow),
                                        ("cube", "htest")])
def test_scene_fractional(scene, mode):
    """A CI scene, every vertex moved to a fraction of a pixel (4 bits)."""
    _, _, commands = prepare(scene, mode)
    model, _ = cosim(moved(commands, 4), 4, name=f"{scene}_{mode}_s4", seed=11)
    assert len(model.fragments) > 1000


@pytest.mark.parametrize("bits", [pytest.param(2, marks=pytest.mark.slow), 8])
def test_random_fractional(bits):
    commands = [config_command()] + random_fractional(50, 20 + bits, bits)
    model, _ = cosim(commands, bits, name=f"random_s{bits}", stall=0.3, seed=bits)
    assert len(model.fragments) > 500


def test_whole_pixels_scaled_draw_the_same_frame():
    """A scene's whole-pixel vertices scaled to 4 subpixel bits: the same
    fragments, frame and counters as the module without subpixel bits."""
    _, _, commands = prepare("cube", "gouraud")
    commands = commands + [{"op": OP_READ_OUT, "body": {}}]
    whole = shade(commands, ShaderConfig(width=SIZE, height=SIZE))
    scaled = shade(moved(commands, 4, jitter=False),
                   ShaderConfig(width=SIZE, height=SIZE, subpixel_bits=4))
    assert scaled.fragments == whole.fragments and scaled.frames == whole.frames


@pytest.mark.parametrize("scene", ["square10", "fill"])
def test_cycles_do_not_change(scene):
    """Subpixel bits cost no cycle: the same scene, scaled to 4 bits, takes
    as many cycles as with whole pixels (status and every fragment's
    cycle), through Verilator."""
    _, _, commands = prepare(scene, "gouraud")
    commands = commands + [{"op": OP_READ_OUT, "body": {}}]
    whole = run_verilated_shader(commands, width=SIZE, height=SIZE)
    scaled = run_verilated_shader(moved(commands, 4, jitter=False), width=SIZE, height=SIZE,
                                  subpixel_bits=4)
    assert scaled.status["cycles"] == whole.status["cycles"]
    assert scaled.frag_cycles == whole.frag_cycles and scaled.fragments == whole.fragments


def test_axi_stream_top_fractional():
    """The AXI4-Stream top with 4 subpixel bits: a triangle's body is a
    word longer, and the frame is the model's."""
    from hshade.hdl.axis import AxiStreamShader, body_words
    from hshade.hdl.shader import Op
    from hshade.sim.host.words import from_words, to_beats, to_words
    from hshade.sim.engines.axis_sim import run_axis
    assert body_words(4)[Op.TRIANGLE] == body_words(0)[Op.TRIANGLE] + 1
    commands = [config_command()] + random_fractional(12, 5, 4, size=16)
    commands.append({"op": OP_READ_OUT, "body": {}})
    assert from_words(to_words(commands, subpixel_bits=4), subpixel_bits=4) == [
        {**c, "body": c["body"] or {"read_out": {"clear": 0}}} for c in commands]
    model = shade(commands, ShaderConfig(width=16, height=16, subpixel_bits=4))
    run = run_axis(AxiStreamShader(width=16, height=16, subpixel_bits=4),
                   to_beats(commands, subpixel_bits=4), gap=0.2, stall=0.2, frame_stall=0.2,
                   seed=3, name="axis_s4")
    assert run.fragments == model.fragments
    assert run.frames == [p for frame in model.frames for p in frame]


def test_generated_verilog_lint(tmp_path):
    """The module with 4 subpixel bits, from the CLI, lint-clean."""
    from hshade.sim.cli import main
    from hshade.sim.flow.verilog import lint
    out = tmp_path / "shader.v"
    assert main(["generate", "-o", str(out), "--param", "subpixel_bits=4"]) == 0
    ok, messages = lint(out, top="shader")
    assert ok, messages
