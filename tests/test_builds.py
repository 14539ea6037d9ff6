"""The module's rate and area builds: ``pixel_interval=1`` (the pixel light
unit's twelve-multiplier form, one pixel a cycle) and ``light_units=1`` (one
light unit time-shared by the vertex passes and the pixels), and both.

Each build through the Amaranth simulator and the Verilator engine against
the model, on CI scenes and random triangles with random stalls; its
parameters checked; its cycles (steady state, square10) and its latency
measured on the RTL."""


import pytest

from hshade.hdl.light import LightUnit
from hshade.hdl.shader import ShadingModule
from hshade.hdl.vertex import VertexStage
from hshade.model.shader import OP_READ_OUT, OP_TRIANGLE, shade
from hshade.formats import ShaderConfig
from hshade.sim.render import build_params, prepare, report
from hshade.sim.engines.shader_sim import run_shader
from hshade.sim.engines.verilator_shader import run_verilated_shader

from test_shader import assert_same_runs, check_run
from test_subpixel_shader import config_command, random_fractional
from unbuilt import unbuilt

SIZE = 64

#: The builds other than the default (pixel_interval=2, light_units=2).
BUILDS = {"pi1": {"pixel_interval": 1}, "lu1": {"light_units": 1},
          "pi1_lu1": {"pixel_interval": 1, "light_units": 1}}


def cosim(commands, build, *, name, stall=0.2, frame_stall=0.0, seed=0, verilator=True):
    """``commands`` + READ_OUT through the model and the Amaranth simulator
    of ``build`` (compared, :func:`check_run`), and through Verilator (the
    same run, event for event)."""
    commands = commands + [{"op": OP_READ_OUT, "body": {}}]
    model = shade(commands, ShaderConfig(width=SIZE, height=SIZE, **build))
    dut = ShadingModule(width=SIZE, height=SIZE, **build)
    run = run_shader(dut, commands, n_fragments=len(model.fragments), stall=stall,
                     frame_stall=frame_stall, seed=seed, name=name)
    check_run(name, model, run)
    if verilator:
        fast = run_verilated_shader(commands, width=SIZE, height=SIZE, **build,
                                    stall=stall, frame_stall=frame_stall, seed=seed)
        assert_same_runs(name, fast, run)
    return model, run


# -- parameters -----------------------------------------------------------------

@pytest.mark.parametrize("params,words", [
    ({"pixel_interval": 3}, "pixel_interval must be 1 or 2, not 3"),
    ({"pixel_interval": True}, "pixel_interval must be 1 or 2, not True"),
    ({"light_units": 0}, "light_units must be 1 or 2, not 0"),
    ({"light_units": "1"}, "light_units must be 1 or 2, not '1'"),
])
def test_bad_builds_are_refused(params, words, unused_units):
    for make in (ShadingModule, ShaderConfig, build_params):
        with pytest.raises(ValueError, match=words):
            make(**params) if make is not build_params else make(params)


def test_unknown_build_parameter():
    with pytest.raises(ValueError, match="unknown build parameter 'width'"):
        build_params({"width": 32})


@pytest.fixture
def unused_units():
    """Units built to read their figures, never elaborated: collected at
    the test's end, silenced (:func:`unbuilt.unbuilt`)."""
    with unbuilt():
        yield


@pytest.mark.parametrize("build,count", [({}, 12), (BUILDS["pi1"], 18), (BUILDS["lu1"], 6),
                                         (BUILDS["pi1_lu1"], 12)])
def test_multipliers_of_each_build(build, count, unused_units):
    """Six multipliers per light unit shared over two cycles, twelve per
    unit of a normal a cycle; one unit or two."""
    module = ShadingModule(width=4, height=4, **build)
    assert module.multipliers == count
    assert module.pixel_interval == build.get("pixel_interval", 2)


def test_shared_vertex_stage_figures(unused_units):
    """A vertex stage on a shared unit: room for a result of every pass
    the unit can hold, its results a cycle in a result FIFO as the own
    unit's are (so the latencies differ by the units' only); no light unit
    of its own."""
    unit = LightUnit(normalize=True, tag_width=4)
    own = VertexStage()
    shared = VertexStage(shared_light=unit)
    assert not shared.own_light and shared.light is unit
    assert shared.result_slots * unit.initiation_interval >= unit.latency + 2
    for mode in (0, 1, 3):
        assert shared.latency_of(mode) - own.latency_of(mode) == (
            unit.latency - own.light.latency)
    assert shared.latency_of(2) == own.latency_of(2)
    with pytest.raises(TypeError, match="shared_light must be a LightUnit"):
        VertexStage(shared_light=3)
    with pytest.raises(ValueError, match="a stage with shared_light has none"):
        VertexStage(shared_light=unit, light_params={"normalize": True})


# -- the same integers -------------------------------------------------------------

def test_one_pixel_a_cycle_draws_the_default_frame():
    """pixel_interval changes the rate only: the model of either build is
    one model, and the RTL of both matches it (the cosimulations below)."""
    _, _, commands = prepare("cube", "htest")
    commands = commands + [{"op": OP_READ_OUT, "body": {}}]
    default = shade(commands, ShaderConfig(width=SIZE, height=SIZE))
    fast = shade(commands, ShaderConfig(width=SIZE, height=SIZE, pixel_interval=1))
    assert fast.fragments == default.fragments and fast.frames == default.frames


def test_one_light_unit_without_normalize_draws_the_default_frame():
    """With one light unit the vertex passes are lit by the pixels' unit,
    which normalizes; without ``normalize`` that unit is the vertex
    stage's, and the frame is the two-unit build's, bit for bit."""
    _, _, commands = prepare("torus", "gouraud")
    one = shade(commands, ShaderConfig(width=SIZE, height=SIZE, normalize=False, light_units=1))
    two = shade(commands, ShaderConfig(width=SIZE, height=SIZE, normalize=False))
    assert one.fragments == two.fragments


# -- cosimulation -----------------------------------------------------------------

#: (build, scene, mode) cosimulated in ``make test``: each build on a scene
#: with passes (the one-unit build's Phong pixels take the unit as the
#: default's do, and both builds draw Phong polygons in the random test
#: below); the rest with ``make test-slow``.
CI_BUILD_SCENES = {("pi1", "cube", "htest"), ("lu1", "torus", "gouraud")}


@pytest.mark.parametrize("build,scene,mode", [
    pytest.param(build, scene, mode,
                 marks=() if (build, scene, mode) in CI_BUILD_SCENES else pytest.mark.slow)
    for build in ("pi1", "lu1")
    for scene, mode in (("sphere", "phong"), ("cube", "htest"), ("torus", "gouraud"))])
def test_scene(build, scene, mode):
    _, _, commands = prepare(scene, mode)
    model, _ = cosim(commands, BUILDS[build], name=f"{scene}_{mode}_{build}", seed=5)
    assert len(model.fragments) > 1000


@pytest.mark.parametrize("build", list(BUILDS))
def test_random_triangles(build):
    """Small, large, thin and partly off-screen triangles in random modes,
    with random stalls on both outputs."""
    commands = [config_command()] + random_fractional(50, 40, 0)
    model, _ = cosim(commands, BUILDS[build], name=f"random_{build}", stall=0.3,
                     frame_stall=0.3, seed=7, verilator=build != "pi1_lu1")
    assert len(model.fragments) > 500


def test_shared_light_under_back_pressure():
    """Many tiny Gouraud and flat triangles, whose passes crowd the shared
    unit, under a fragment output refused nine cycles in ten: a pass's
    result is never refused (the vertex stage has room for it), so the
    pixels behind it never wait on the rasterizer, which waits on them."""
    commands = [config_command()] + [
        c for c in random_fractional(50, 41, 0) if c["op"] == OP_TRIANGLE]
    for c in commands[1:]:
        c["body"]["triangle"]["mode"] = 1 if c["body"]["triangle"]["mode"] != 0 else 0
    cosim(commands, BUILDS["lu1"], name="shared_back_pressure", stall=0.9, seed=3,
          verilator=False)


# -- cycles -------------------------------------------------------------------------

@pytest.mark.parametrize("mode", ["flat", "gouraud", "phong", "htest"])
def test_one_pixel_a_cycle_at_steady_state(mode):
    """``pixel_interval=1``: every polygon after the first costs a cycle a
    pixel, with no bubble between spans or polygons; square10 in 110
    cycles a square or fewer."""
    rep = report("square10", mode, "verilator", build=BUILDS["pi1"])
    assert rep["steady_cycles_per_pixel"] == 1.0
    assert rep["cycles_per_square"] <= 110
    assert rep["build"] == {"pixel_interval": 1, "light_units": 2}


@pytest.mark.parametrize("mode", ["phong", "gouraud"])
def test_one_light_unit_costs_its_passes(mode):
    """``light_units=1``: a Phong polygon has no pass and costs what it does
    on two units; a Gouraud polygon's three passes take the unit for two
    cycles each, at most."""
    two = report("square10", mode, "verilator")
    one = report("square10", mode, "verilator", build=BUILDS["lu1"])
    extra = one["total_cycles"] - two["total_cycles"]
    if mode == "phong":
        assert extra == 0
    else:
        assert 0 < extra <= 3 * 2 * len(one["polygons"])


@pytest.mark.parametrize("mode", ["phong", "flat", "gouraud", "htest", "adaptive"])
def test_shared_latency_is_the_rtl_latency(mode):
    """The one-unit module's latency for each mode (its schedule) measured
    on the RTL, as tests/test_schedule.py measures the default build's:
    a pass-mode triangle's result FIFO adds a cycle, and its first pixel
    then waits one for the unit's phase, which the schedule counts."""
    from hshade.sim.flow.schedule import schedule
    from test_schedule import _shader_run
    sched = schedule("shader", {"width": 4, "height": 4, "light_units": 1})
    cycles, run = _shader_run(mode, 1, build=BUILDS["lu1"])
    assert run.cmd_cycles[-1] == 1
    assert cycles == sched["latency_by_mode"][mode]


# -- the builds table -----------------------------------------------------------------

def _fake_cycles(steady):
    square = {f"square10/{mode}": {"cycles_per_square": 100 * steady + 5,
                                   "cycles_per_pixel": steady + 0.05,
                                   "steady_cycles_per_pixel": steady}
              for mode in ("flat", "gouraud", "phong", "htest")}
    return {**square, "steady_worst": steady}


def _write(folder, build, device, seed, figures):
    import json
    from hshade.sim.studies.builds import synth_file_name
    (folder / synth_file_name(build, device, seed)).write_text(json.dumps(figures))


def test_efficiency_rows_from_synth_results(tmp_path):
    """Mpixel/s at the lower seed's Fmax over the worst steady state, per
    1,000 LUT4 and per DSP block; a build that does not fit keeps its
    message; the references follow."""
    from hshade.sim.studies.builds import REFERENCES, efficiency_rows, format_rows, synth_results
    base = {"device": "ecp5-85k", "lut4": 20000, "ff": 16000, "dsp": 20, "bram": 19}
    _write(tmp_path, "pixel_interval=1", "ecp5-85k", 1, {**base, "fmax_mhz": 104.0})
    _write(tmp_path, "pixel_interval=1", "ecp5-85k", 2, {**base, "fmax_mhz": 100.0})
    _write(tmp_path, "pixel_interval=1", "ecp5-25k", 1, {"error": "needs 32 of 28 DSP"})
    _write(tmp_path, "pixel_interval=1", "ecp5-25k", 2, {"error": "needs 32 of 28 DSP"})
    synth = {("pixel_interval=1", device): synth_results(tmp_path, "pixel_interval=1", device,
                                                         run_missing=False)
             for device in ("ecp5-85k", "ecp5-25k")}
    rows = efficiency_rows({"pixel_interval=1": _fake_cycles(1.0)}, synth)
    fits, full = rows[0], rows[1]
    assert fits["mpixel_s"] == 100.0 and fits["per_klut"] == 5.0 and fits["per_dsp"] == 5.0
    assert full["error"] == "needs 32 of 28 DSP"
    assert [row["reference"] for row in rows[2:]] == list(REFERENCES)
    table = format_rows(rows)
    assert "104.0 / 100.0" in table and "needs 32 of 28 DSP" in table
    assert "| paper's chip (ICCE 1998) |" in table


def test_a_result_of_another_build_is_refused(tmp_path):
    from hshade.sim.studies.builds import synth_results
    _write(tmp_path, "light_units=1", "ecp5-25k", 1,
           {"device": "ecp5-25k", "params": {"pixel_interval": 1}, "fmax_mhz": 90.0})
    with pytest.raises(ValueError, match="params is .* not {'light_units': 1}"):
        synth_results(tmp_path, "light_units=1", "ecp5-25k", run_missing=False)


def test_builds_cli(tmp_path, monkeypatch, capsys):
    """``hshade builds --synth-dir DIR --no-synth`` prints the cycles and
    the table from the results there; a missing folder is a usage error."""
    import hshade.sim.studies.builds as builds
    from hshade.sim.cli import main
    monkeypatch.setattr(builds, "build_cycles", lambda build, engine: _fake_cycles(
        {"default": 2.0, "pixel_interval=1": 1.0, "light_units=1": 2.043}[build]))
    monkeypatch.setattr(builds, "SCENE_MODES", (("square10", ("flat", "gouraud", "phong",
                                                              "htest")),))
    monkeypatch.setattr(builds, "DIFFERENCE_FRAMES", (("cube",), ("gouraud",), 16))
    base = {"device": "ecp5-25k", "lut4": 19000, "ff": 15000, "dsp": 26, "bram": 19}
    for seed, fmax in ((1, 100.0), (2, 97.0)):
        _write(tmp_path, "default", "ecp5-25k", seed, {**base, "fmax_mhz": fmax})
    assert main(["builds", "--synth-dir", str(tmp_path), "--no-synth",
                 "--device", "ecp5-25k"]) in (0, None)
    out = capsys.readouterr().out
    assert "| 2 cycles/pixel, two light units (12 multipliers) | ecp5-25k | 19,000 |" in out
    assert "100.0 / 97.0 | 2.000 | 48.5 |" in out
    assert "not synthesized" in out
    assert main(["builds", "--synth-dir", str(tmp_path / "none")]) == 2
    assert "--synth-dir" in capsys.readouterr().err


def test_one_light_unit_is_within_one_lsb_of_the_default():
    """The one-unit build's vertex passes go through the normalizing unit:
    its frames are within 1 LSB of the default build's."""
    from hshade.sim.studies.builds import shared_light_difference
    diff = shared_light_difference(("sphere",), ("flat", "gouraud"), 64)
    assert max(row["max_lsb"] for row in diff.values()) <= 1


# -- the Verilog ------------------------------------------------------------------------

@pytest.mark.parametrize("argv", [
    ["--param", "pixel_interval=1"], ["--param", "light_units=1"],
    ["--bus", "axi-stream", "--param", "pixel_interval=1", "--param", "tdata_width=128",
     "--param", "light_units=1"],
])
def test_generate_each_build_and_lint(argv, tmp_path):
    from hshade.sim.cli import main
    from hshade.sim.flow.verilog import lint
    out = tmp_path / "hshade_build.v"
    assert main(["generate", "-o", str(out), "--param", "width=16", "--param", "height=16",
                 *argv]) == 0
    ok, messages = lint(out, top="hshade_build")
    assert ok, messages


def test_generate_refuses_a_build_that_does_not_exist(tmp_path, capsys):
    from hshade.sim.cli import main
    assert main(["generate", "-o", str(tmp_path / "x.v"), "--param", "light_units=3"]) == 2
    err = capsys.readouterr().err
    assert "light_units must be 1 or 2, not 3" in err and len(err.strip().splitlines()) == 1
