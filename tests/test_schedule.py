"""The schedules that the pipeline builder reports (sim/flow/schedule.py): each
unit's latency against the one measured on its RTL, for several parameter
sets; the public latency constants; the schedule's rows; and the step
tables of docs/, which must be what ``hshade schedule`` prints now."""

import pathlib
from dataclasses import asdict

import pytest

from hshade.formats import RasterConfig
from hshade.hdl.pipeline import schedule_of
from hshade.sim.engines.harness import run_stream
from hshade.sim.flow.schedule import (DOCS, SCHEDULED_UNITS, doc_block_text, doc_blocks,
                                 format_schedule, schedule)
from hshade.sim.flow.units import ParameterError, build_unit


ROOT = pathlib.Path(__file__).resolve().parent.parent

#: (unit, parameters): the defaults and builds whose datapaths differ (no
#: interpolation remainder, split and unsplit products, a wide and an
#: unsigned dividend, a narrow log, the four light builds, a tag).
CASES = [
    ("log2", {}), ("log2", {"width": 8, "frac_bits": 7, "table_size": 128}),
    ("log2", {"width": 24, "frac_bits": 22, "guard_bits": 0}),
    ("exp2", {}), ("exp2", {"table_size": 16, "mant_frac": 14}),
    ("divider", {}), ("divider", asdict(RasterConfig().divider)),
    ("divider", {"a_width": 8, "b_width": 6, "a_signed": False, "table_size": 16}),
    ("power", {}), ("power", {"log_frac": 12}),
    ("light", {}), ("light", {"normalize": True}), ("light", {"per_cycle": True}),
    ("light", {"per_cycle": True, "normalize": True}), ("light", {"tag_width": 12}),
]


def _one_item(dut):
    """An input payload of zeros for ``dut``'s ``i`` stream."""
    from amaranth.lib import data

    def zeros(shape):
        if isinstance(shape, data.ArrayLayout):
            return [zeros(shape.elem_shape) for _ in range(shape.length)]
        if isinstance(shape, data.Layout):
            return {name: zeros(field.shape) for name, field in shape}
        return 0
    return zeros(dut.i.payload.shape())


def _rtl_latency(dut):
    """Cycles from the one input taken to its output, in the Amaranth
    simulator with no gap and no stall."""
    run = run_stream(dut, [_one_item(dut)], gap=0, stall=0, name="latency")
    return run.latencies[0]


@pytest.mark.parametrize("unit,params", CASES, ids=[f"{u}-{'-'.join(map(str, p.values()))}"
                                                     for u, p in CASES])
def test_schedule_latency_is_the_rtl_latency(unit, params):
    sched = schedule(unit, params)
    dut = build_unit(unit, params)
    assert sched["latency"] == dut.latency == _rtl_latency(dut)
    assert max(r["step"] for r in sched["steps"]) == sched["latency"]


def test_public_latency_constants_are_the_builder_s():
    from hshade.hdl import divider, exp2, log2, power
    from hshade.hdl.raster.setup import LANE_STAGES
    assert (log2.LOG2_LATENCY, exp2.EXP2_MANTISSA_LATENCY, exp2.EXP2_LATENCY,
            divider.DIVIDER_LATENCY, power.SCALE_LOG_LATENCY, power.POWER_LATENCY) == \
        (5, 3, 5, 15, 2, 12)
    assert LANE_STAGES == 3 + divider.DIVIDER_LATENCY + 7
    with pytest.raises(AttributeError):
        log2.NO_SUCH_LATENCY


@pytest.mark.parametrize("params", [{}, {"width": 17, "height": 9}, {"tag_width": 12},
                                    {"attr_frac": 10}, {"width": 1024, "height": 1024},
                                    {"subpixel_bits": 4}, {"subpixel_bits": 8}])
def test_setup_stages_are_the_builder_s(params):
    """The set-up's two stages, measured: the triangle steps and the lane
    steps (three before the divider, seven after it), the same for every
    configuration; SETUP_LATENCY is their sum with the issue and the
    record register."""
    from hshade.hdl import divider
    from hshade.hdl.raster import setup
    assert setup.setup_stages(RasterConfig(**params)) == (7, 3 + divider.DIVIDER_LATENCY + 7)
    assert (setup.TRIANGLE_STAGES, setup.LANE_STAGES, setup.SETUP_LATENCY) == (7, 25, 41)
    from amaranth.hdl import Fragment
    dut = setup.TriangleSetup(**params)
    assert dut.latency == setup.SETUP_LATENCY
    Fragment.get(dut, None)
    with pytest.raises(AttributeError):
        setup.NO_SUCH_LATENCY


def test_every_divider_has_the_default_latency():
    """DIVIDER_LATENCY is the default divider's; the set-up embeds another."""
    from hshade.hdl.divider import DIVIDER_LATENCY
    assert {schedule(u, p)["latency"] for u, p in CASES if u == "divider"} == {DIVIDER_LATENCY}


def test_rows_name_the_steps_and_their_registers():
    sched = schedule("divider")
    rows = {(r["step"], r["name"]): r["values"] for r in sched["steps"]}
    assert rows[(1, "div_abs")] == ["div_abs_amag", "div_abs_aneg"]
    assert rows[(1, "div_log2_lead")][0] == "div_log2_lead_exp"      # log2 B beside |A|
    assert rows[(sched["latency"], "div_sign")] == ["div_sign_quot", "div_sign_divzero"]
    steps = [r["step"] for r in sched["steps"]]
    assert steps == sorted(steps) and set(steps) == set(range(1, sched["latency"] + 1))
    # |A| waits beside log2 B and the antilog: a ring, then one register
    amag = [(d["from"], d["to"], d["ring"]) for d in sched["delays"]
            if d["value"] == "div_abs_amag"]
    assert amag == [(1, 9, True), (9, 10, False)]


def test_text_form():
    text = format_schedule(schedule("log2"))
    lines = text.splitlines()
    assert lines[0] == "log2: latency 5"
    assert lines[1].split() == ["step", "name", "made", "there"]
    assert lines[2].split()[:3] == ["1", "log2_lead", "log2_lead_exp,"]
    assert "delays (value: from step -> to step)" in lines
    assert "  valid: 0 -> 5" in lines
    held = format_schedule(schedule("light"))
    assert "  diffuse: 3 -> 15 (ring)" in held.splitlines()
    assert held.splitlines()[-1].startswith("held: ")


def test_units_without_a_schedule_are_refused():
    with pytest.raises(ParameterError, match="unit 'raster' has no schedule"):
        schedule("raster")
    with pytest.raises(ParameterError, match="unit 'depth' has no schedule"):
        schedule("depth")
    with pytest.raises(ParameterError, match="unknown unit 'nope'"):
        schedule("nope")
    # every unit with a schedule has its latency measured on the RTL here
    assert set(SCHEDULED_UNITS) <= {u for u, _ in CASES} | {"setup", "shader"}


def test_schedule_of_a_unit_is_that_of_its_build():
    from amaranth.hdl import Fragment
    from hshade.hdl.log2 import Log2Unit
    from hshade.hdl.pipeline import measure
    unit = Log2Unit()
    sched = schedule_of(unit)
    assert sched["unit"] == "Log2Unit" and sched["latency"] == 5
    stage = measure(lambda m: unit.build(m, None))
    assert schedule_of(stage)["steps"] == sched["steps"]
    Fragment.get(unit, None)


@pytest.mark.parametrize("doc", DOCS)
def test_docs_quote_the_current_schedules(doc):
    """Every schedule block of the document is what ``hshade schedule``
    prints now (refresh them with ``python -m hshade.sim.flow.schedule --docs``)."""
    text = (ROOT / doc).read_text()
    blocks = doc_blocks(text)
    assert blocks, f"{doc} has no schedule block"
    for unit, params, quoted in blocks:
        assert quoted == doc_block_text(unit, params), (
            f"{doc}: the schedule of {unit} {params} has changed; run "
            f"python -m hshade.sim.flow.schedule --docs")


def test_schedule_command_json(capsys):
    """``hshade schedule --json``: the keys the docs name, and the latency
    the unit reports."""
    import json
    from hshade.hdl.divider import DIVIDER_LATENCY
    from hshade.sim.cli import main
    assert main(["schedule", "--unit", "divider", "--json"]) == 0
    sched = json.loads(capsys.readouterr().out)
    assert sched["unit"] == "divider" and sched["latency"] == DIVIDER_LATENCY
    assert all(set(row) >= {"step", "name", "values"} for row in sched["steps"])
    assert max(row["step"] for row in sched["steps"]) == DIVIDER_LATENCY


def test_schedule_command_refuses_a_bad_parameter(capsys):
    from hshade.sim.cli import main
    assert main(["schedule", "--unit", "log2", "--param", "table_size=3"]) == 2
    assert "table_size must be a power of two, not 3" in capsys.readouterr().err


# -- the set-up and the whole module: schedules put together -------------------

#: A triangle with pixels on its first row: (0, 0), (20, 0), (0, 20).
CORNER = [(0, 0), (20, 0), (0, 20)]


@pytest.mark.parametrize("params", [{}, {"width": 16, "height": 16, "tag_width": 4}],
                         ids=["default", "16x16-tag4"])
def test_setup_schedule_latency_is_the_rtl_latency(params):
    """The set-up's schedule: the triangle stage's steps, lane 0 through the
    lane stage, lane 7 and the record; its latency is the unit's and the
    cycles from a real triangle taken to its record valid on the RTL (the
    record the model's)."""
    from hshade.hdl.raster import TriangleSetup, setup_stages
    from hshade.model.setup import record_payload, setup, triangle_payload
    sched = schedule("setup", params)
    dut = TriangleSetup(**params)
    triangle = triangle_payload([(x, y, z) for (x, y), z in zip(CORNER, (1000, 2000, 3000))],
                                [(255, 0, 0), (0, 255, 0), (0, 0, 255)], tag=3)
    record = setup(triangle, dut.cfg)
    assert record is not None
    run = run_stream(dut, [triangle], gap=0, stall=0, name="setup_latency")
    assert run.outputs == [record_payload(record)]
    assert sched["latency"] == dut.latency == run.latencies[0]
    steps = [r["step"] for r in sched["steps"]]
    assert steps == sorted(steps) and steps[-1] == sched["latency"]
    triangle_steps, lane_steps = setup_stages(dut.cfg)
    rows = {r["name"]: r["step"] for r in sched["steps"]}
    assert rows["triangle.normalize"] == triangle_steps
    assert rows["lanes.issue"] == triangle_steps + 1
    from hshade.hdl.divider import DIVIDER_LATENCY
    # the divider's last step, after the lanes' three before it
    assert rows["lanes.div_sign"] == triangle_steps + 1 + 3 + DIVIDER_LATENCY
    assert rows["lanes.start_sum"] == triangle_steps + 1 + lane_steps
    assert rows["lanes.last"] == rows["lanes.start_sum"] + 7
    assert sched["steps"][-1]["name"] == "record"
    assert max(d["to"] for d in sched["delays"]) == triangle_steps + 1 + lane_steps


def _shader_run(mode, configs, build=None):
    """A 4 x 4 module (of ``build``, tests/test_builds.py), ``configs``
    CONFIG commands and a triangle of ``mode``: the cycles from the
    triangle taken to its first fragment."""
    from hshade.hdl.shader import ShadingModule
    from hshade.model.light import LightSetup
    from hshade.model.scene import builtin_scene
    from hshade.model.shader import OP_CONFIG, triangle_command
    from hshade.model.vertex import MODE_NAMES
    from hshade.sim.render import threshold_of
    from hshade.sim.engines.shader_sim import run_shader
    lighting = builtin_scene("square10").lighting
    light = LightSetup.from_lighting(lighting, threshold=threshold_of(lighting))
    up = [0, 0, 1 << 14]
    mode_number = {name: number for number, name in MODE_NAMES.items()}[mode]
    commands = ([{"op": OP_CONFIG, "body": {"config": light.port_value()}}] * configs
                + [triangle_command(CORNER, [100] * 3, [up] * 3, up, mode_number)])
    run = run_shader(ShadingModule(width=4, height=4, **(build or {})), commands,
                     name=f"latency_{mode}")
    assert len(run.cmd_cycles) == len(commands) and run.frag_cycles
    return run.frag_cycles[0] - run.cmd_cycles[-1], run


def test_shader_schedule_rows():
    sched = schedule("shader", {"width": 4, "height": 4})
    names = [r["name"] for r in sched["steps"]]
    assert names == ["decoder", "vertex", "tri_skid", "raster.setup", "raster.walker",
                     "raster_skid", "pixel_light", "lit_skid", "depth"]
    rows = {r["name"]: r["step"] for r in sched["steps"]}
    from hshade.hdl.raster import Rasterizer
    assert rows["raster.walker"] - rows["tri_skid"] == Rasterizer.latency == 48
    assert rows["raster.setup"] - rows["tri_skid"] == schedule("setup")["latency"]
    assert sched["steps"][-1]["step"] == sched["latency"] == sched["latency_by_mode"]["phong"]
    by_mode = sched["latency_by_mode"]
    assert (by_mode["adaptive"] > by_mode["gouraud"] == by_mode["htest"] > by_mode["flat"]
            > by_mode["phong"])
    # the figure does not depend on the viewport
    assert schedule("shader")["latency_by_mode"] == by_mode


@pytest.mark.parametrize("mode", ["phong", "flat", "gouraud", "htest", "adaptive"])
def test_shader_schedule_latency_is_the_rtl_latency(mode):
    """The whole module's latency for each mode, from a TRIANGLE command
    taken right after a CONFIG (at cycle 1 after reset, when neither light
    unit makes it wait for its phase) to its first fragment on ``frag``,
    measured on the 4 x 4 module; the formal proof's bound (sim/flow/formal.py)
    counts the Phong one from reset, a cycle more."""
    sched = schedule("shader", {"width": 4, "height": 4})
    cycles, run = _shader_run(mode, 1)
    assert run.cmd_cycles[-1] == 1
    assert cycles == sched["latency_by_mode"][mode]
    if mode == "phong":
        assert cycles == sched["latency"]


def test_shader_latency_waits_for_the_light_unit_s_phase():
    """A Phong triangle taken a cycle later (after two CONFIG commands) has
    its first fragment reach the pixel light unit on an odd cycle of its
    phase: it waits one, which the schedule's figure leaves out."""
    cycles, run = _shader_run("phong", 2)
    assert run.cmd_cycles[-1] == 2
    assert cycles == schedule("shader", {"width": 4, "height": 4})["latency"] + 1


@pytest.mark.parametrize("unit", ["setup", "shader"])
def test_schedule_command_of_a_composed_schedule(unit, capsys):
    """``hshade schedule --unit setup|shader``: the text form (with its
    notes) and the JSON, whose latency is the unit's."""
    import json
    from hshade.sim.cli import main
    from hshade.sim.flow.units import build_unit
    assert main(["schedule", "--unit", unit]) == 0
    text = capsys.readouterr().out.splitlines()
    sched = schedule(unit)
    assert text[0] == f"{unit}: latency {sched['latency']}"
    assert any(line.startswith("note: ") for line in text)
    assert main(["schedule", "--unit", unit, "--json"]) == 0
    loaded = json.loads(capsys.readouterr().out)
    assert loaded == json.loads(json.dumps(sched))
    assert set(loaded) >= {"unit", "params", "latency", "steps", "delays", "held"}
    assert max(row["step"] for row in loaded["steps"]) == loaded["latency"]
    if unit == "setup":
        from hshade.hdl.raster.setup import SETUP_LATENCY
        assert loaded["latency"] == SETUP_LATENCY


@pytest.mark.parametrize("unit", ["setup", "shader"])
def test_schedule_command_refuses_a_bad_viewport(unit, capsys):
    from hshade.sim.cli import main
    assert main(["schedule", "--unit", unit, "--param", "width=0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("hshade: error: ") and err.count("\n") == 1 and "width" in err
