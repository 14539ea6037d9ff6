"""The shading module end to end: whole scenes in every mode, RTL against the
model, fragments and final buffers, with random stalls on the fragment and
frame outputs; 300 random triangles in random modes; a reset mid-frame; and
the engines' hang detector. The Amaranth simulator and the Verilator engine
take every command, fragment and frame word on the same cycle."""

import functools
import re

import numpy as np
import pytest


from hshade.hdl.shader import ShadingModule
from hshade.model.shader import shade, triangle_command, OP_CONFIG, OP_READ_OUT, OP_CLEAR
from hshade.formats import ShaderConfig
from hshade.formats import MODE_NAMES, NORMAL, SCREEN_DEPTH
from hshade.sim.engines.harness import CosimMismatch, refusal_cycles
from hshade.sim.render import prepare, MODES
from hshade.sim.engines.shader_sim import run_shader
from hshade.sim.engines.runs import ResetPoint, ShaderHang, hang_window, quiet_cycles
from hshade.sim.engines.verilator_shader import run_verilated_shader


ENGINES = ("amaranth", "verilator")

#: What the two engines must agree on, event for event.
SAME_IN_BOTH = ("fragments", "frag_cycles", "cmd_cycles", "frames", "frame_cycles", "status",
                "cycles")


def run_engine(engine, commands, *, size, width=None, height=None, n_fragments=None,
               **kwargs):
    """``commands`` through the Amaranth simulator or the Verilator engine,
    with buffers of ``size`` x ``size`` (or ``width`` x ``height``)."""
    width, height = width or size, height or size
    if engine == "amaranth":
        return run_shader(ShadingModule(width=width, height=height), commands,
                          n_fragments=n_fragments, **kwargs)
    kwargs.pop("name", None)
    return run_verilated_shader(commands, width=width, height=height, **kwargs)


def assert_same_runs(name, fast, run):
    """The Verilator engine's run ``fast`` event for event as the Amaranth
    simulator's ``run``."""
    for field in SAME_IN_BOTH:
        assert getattr(fast, field) == getattr(run, field), f"{name}: Verilator's {field} differ"


def check_run(name, model, run, *, decisions=True):
    """``run`` (a ShaderRun) against ``model`` (the model's result for the same
    commands): fragments (order, x, y, z, rgb, passed, polygon), the read-out
    buffers, the Phong decisions (unless ``decisions`` is False: the
    Verilator engine does not see them) and the status counters."""
    for k, (want, got) in enumerate(zip(model.fragments, run.fragments)):
        if want != got:
            raise CosimMismatch(f"{name}: fragment {k} (polygon {want['poly']}, cycle "
                                f"{run.frag_cycles[k]}): RTL {got}, model {want}")
    assert len(run.fragments) == len(model.fragments), name
    assert run.frames == [w for frame in model.frames for w in frame], \
        f"{name}: the read-out buffers differ"
    assert not decisions or run.phong == model.phong, f"{name}: Phong decisions differ"
    status = run.status
    assert status["polygons"] == model.polygons
    assert status["phong_polygons"] == model.phong_polygons
    assert status["fragments"] == model.written


def cosim_frame(commands, *, name, stall=0.2, frame_stall=0.0, seed=0, size=64):
    """Run ``commands`` + READ_OUT through model and RTL; compare them
    (:func:`check_run`), and the RTL with the Verilator engine."""
    commands = commands + [{"op": OP_READ_OUT, "body": {}}]
    model = shade(commands, ShaderConfig(width=size, height=size))
    stalls = dict(stall=stall, frame_stall=frame_stall, seed=seed)
    run = run_engine("amaranth", commands, size=size, name=name,
                     n_fragments=len(model.fragments), **stalls)
    check_run(name, model, run)
    # the generated Verilog under Verilator, with the same stalls: the same
    # fragments, buffers, counters, and every event on the same cycle
    assert_same_runs(name, run_engine("verilator", commands, size=size, **stalls), run)
    return model, run


#: The scene and mode pairs cosimulated in ``make test``: each scene once and
#: each mode once; the other twelve run with ``make test-slow``.
CI_SCENE_MODES = {("square10", "gouraud"), ("fill", "flat"), ("sphere", "htest"),
                  ("cube", "phong"), ("sphere", "adaptive")}


@pytest.mark.parametrize("scene,mode", [
    pytest.param(scene, mode, marks=() if (scene, mode) in CI_SCENE_MODES else pytest.mark.slow)
    for scene in ("square10", "fill", "sphere", "cube") for mode in MODES])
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
                                         rng.integers(len(MODE_NAMES))))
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


def test_frame_stall():
    """Random stalls on ``frame`` as well: the same buffers, and the same
    cycles in both engines."""
    _, _, commands = prepare("square10", "gouraud", 16)
    model, run = cosim_frame(commands[:9], name="frame_stall", stall=0.3, frame_stall=0.5,
                             seed=11, size=16)
    gaps = np.diff(run.frame_cycles)
    assert len(run.frames) == 16 * 16 and gaps.min() == 1 and gaps.max() > 2


RESET_SIZE = 32


@functools.lru_cache(maxsize=None)
def reset_run(engine, reset_after, jam):
    """The model's frame and ``engine``'s run of ``test_reset_mid_frame``'s
    case (cached: the Verilator case compares its cycles with the Amaranth
    run)."""
    size = RESET_SIZE
    _, _, before = prepare("sphere", "phong", size)
    _, _, after = prepare("cube", "gouraud", size)
    after = [{"op": OP_CLEAR, "body": {}}] + after + [{"op": OP_READ_OUT, "body": {}}]
    model = shade(after, ShaderConfig(width=size, height=size))
    run = run_engine(engine, before, size=size, stall=0.33, seed=7,
                     name=f"reset_{reset_after}_{jam}", n_fragments=len(model.fragments),
                     reset=ResetPoint(reset_after, jam, after))
    return model, run


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("reset_after, jam", [(1, 0), (137, 0), (300, 0), (300, 400)])
def test_reset_mid_frame(reset_after, jam, engine):
    """A reset in the middle of a frame drops everything in flight: a frame
    sent after it comes out exactly as the model draws it alone. The reset
    (one cycle) comes once ``reset_after`` fragments of the first frame have
    come out and the fragment output has then been stalled ``jam`` cycles
    (so that every step fills up). It leaves the depth and colour buffers as
    they are (memories), so the frame after it starts with a CLEAR. Both
    engines run the frame after the reset on the same cycles (the stall
    stream runs on across the reset, so they reset at the same draw too)."""
    name = f"reset_{reset_after}_{jam}_{engine}"
    model, run = reset_run(engine, reset_after, jam)
    if engine == "verilator":
        assert_same_runs(name, run, reset_run("amaranth", reset_after, jam)[1])
    check_run(name, model, run, decisions=engine == "amaranth")


@pytest.mark.parametrize("engine", ENGINES)
def test_reset_point_never_reached(engine):
    """A reset point past the end of the first command list is an error, not
    a run without a reset."""
    size = 16
    _, _, commands = prepare("square10", "flat", size)
    with pytest.raises(CosimMismatch, match=r"^shader \(before the reset\): idle after \d+ "
                       r"fragments, so the reset point \(1000000 fragments\) was never reached$"):
        run_engine(engine, commands, size=size, reset=ResetPoint(fragments=10**6))


def fill_commands(size):
    """The two commands of ``fill``: CONFIG and one triangle over half the
    viewport."""
    _, _, commands = prepare("fill", "flat", size)
    assert len(commands) == 2
    return commands


def test_heavy_stall_is_no_hang():
    """A run that is slow only because its output is stalled 96 % of the
    time finishes: 2016 fragments in some 49,000 cycles, more than a limit
    of 1,000 + 5,000 per command + 8 per pixel would allow."""
    commands = fill_commands(64)
    model = shade(commands, ShaderConfig(width=64, height=64))
    run = run_verilated_shader(commands, stall=0.96, seed=0)
    check_run("fill_stalled", model, run, decisions=False)
    assert run.cycles > 1000 + 5000 * 2 + 8 * 64 * 64


@pytest.mark.slow
def test_heavy_stall_same_cycles():
    """The heavily stalled run in the Amaranth simulator too (its 49,000
    cycles are slow there): the same events on the same cycles."""
    commands = fill_commands(64)
    assert_same_runs("fill_stalled", run_verilated_shader(commands, stall=0.96),
                     run_shader(ShadingModule(width=64, height=64), commands, stall=0.96))


def stuck_runs(commands, size=16, **kwargs):
    """The messages of both engines' :class:`ShaderHang` for ``commands``."""
    messages = []
    for engine in ENGINES:
        with pytest.raises(ShaderHang) as info:
            run_engine(engine, commands, size=size, **kwargs)
        messages.append(str(info.value))
    assert messages[0] == messages[1], "the engines' messages differ"
    return messages[0]


def stuck_cycles(message):
    """The cycle a hang was found at and the last cycle anything was taken."""
    found = re.search(r"at cycle (\d+):.*last progress at cycle (\d+)$", message)
    return int(found[1]), int(found[2])


def test_hang_fragment_never_taken():
    """``frag.ready`` never high: both engines find the hang one window
    after the last command was taken, on the same cycle."""
    message = stuck_runs(fill_commands(16), stall=1.0)
    assert re.fullmatch(r"shader: stuck \(nothing taken for \d+ cycles\) at cycle \d+: "
                        r"2 of 2 commands sent, 0 fragments and 0 frame words taken; "
                        r"last progress at cycle \d+", message), message
    cycle, last = stuck_cycles(message)
    assert cycle == last + hang_window(16, 16, stall16=65536) + 1


def test_hang_frame_never_taken():
    """``frame.ready`` never high: a READ_OUT whose first word waits
    forever."""
    message = stuck_runs([{"op": OP_READ_OUT, "body": {}}], frame_stall=1.0)
    assert "1 of 1 commands sent, 0 fragments and 0 frame words taken" in message
    cycle, last = stuck_cycles(message)
    assert cycle == last + hang_window(16, 16, frame_stall16=65536) + 1


def test_max_cycles():
    """An absolute limit: the same message from both engines."""
    message = stuck_runs(fill_commands(16), max_cycles=50)
    assert message.startswith("shader: max_cycles (50) reached at cycle 50: 2 of 2 commands "
                              "sent, 0 fragments"), message


def quiet_cases(size):
    """Command streams with long quiet stretches: a CLEAR of written
    buffers (a clear of clean ones has nothing to sweep) with a READ_OUT
    waiting behind it; a FIFO full of triangles walked row by row without a
    pixel after the last command was taken."""
    config = fill_commands(size)[0]
    normals = NORMAL.quantize(np.array([[0.0, 0.0, 1.0]] * 3))
    empty = triangle_command(np.array([(-30, -5), (-30, 40), (1, 40)]), [9, 9, 9], normals,
                             normals[0], MODES["gouraud"])
    read_out = {"op": OP_READ_OUT, "body": {}}
    return {"clear": fill_commands(size) + [{"op": OP_CLEAR, "body": {}}, read_out],
            "empty_triangles": [config] + [empty] * 40 + [read_out]}


@pytest.mark.parametrize("case", ["clear", "empty_triangles"])
def test_quiet_bound_holds(case):
    """The longest stretch without a command or an output taken, at full
    rate, is within :func:`quiet_cycles` (and not far below it)."""
    size = 16
    run = run_verilated_shader(quiet_cases(size)[case], width=size, height=size)
    assert (case == "clear") == bool(run.fragments)
    longest = np.diff(sorted(run.cmd_cycles + run.frame_cycles + run.frag_cycles)).max()
    assert quiet_cycles(size, size) / 8 < longest <= quiet_cycles(size, size)


def test_hang_window():
    """The window grows with the stall probability, stays finite when the
    output is never ready, and is twice the quiet bound without stalls."""
    quiet = quiet_cycles(16, 16)
    assert hang_window(16, 16) == 2 * quiet
    windows = [hang_window(16, 16, stall16=int(p * 65536)) for p in (0.2, 0.9, 0.99, 0.999)]
    assert windows == sorted(windows) and windows[-1] - windows[0] > 20_000
    assert refusal_cycles(65536) == 1
    # a refusal run longer than the window's share: probability <= 2^-40
    assert 0.95 ** refusal_cycles(int(0.95 * 65536)) <= 2.0 ** -40


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("kwargs, error, message", [
    ({"stall": 1.5}, ValueError, "stall must be a probability in 0..1, not 1.5"),
    ({"frame_stall": -0.1}, ValueError, "frame_stall must be a probability in 0..1, not -0.1"),
    ({"stall": "0.5"}, ValueError, "stall must be a probability in 0..1, not '0.5'"),
    ({"reset": 3}, TypeError, "reset must be a ResetPoint or None, not 3"),
])
def test_engine_arguments(engine, kwargs, error, message):
    """Checked before the module is touched (so None stands for the
    Amaranth simulator's module: one made and never simulated would warn)."""
    with pytest.raises(error, match=re.escape(message)):
        if engine == "amaranth":
            run_shader(None, [], **kwargs)
        else:
            run_verilated_shader([], width=16, height=16, **kwargs)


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
