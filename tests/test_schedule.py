"""The schedules that the pipeline builder reports (sim/schedule.py): each
unit's latency against the one measured on its RTL, for several parameter
sets; the public latency constants; the schedule's rows; and the step
tables of docs/, which must be what ``hshade schedule`` prints now."""

import pathlib
from dataclasses import asdict

import pytest

from hshade.formats import RasterConfig
from hshade.hdl.pipeline import schedule_of
from hshade.sim.harness import run_stream
from hshade.sim.schedule import (DOCS, SCHEDULED_UNITS, doc_block_text, doc_blocks,
                                 format_schedule, schedule)
from hshade.sim.units import ParameterError, build_unit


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
    from hshade.hdl.setup import LANE_STAGES
    assert (log2.LOG2_LATENCY, exp2.EXP2_MANTISSA_LATENCY, exp2.EXP2_LATENCY,
            divider.DIVIDER_LATENCY, power.SCALE_LOG_LATENCY, power.POWER_LATENCY) == \
        (5, 3, 5, 15, 2, 12)
    assert LANE_STAGES == 3 + divider.DIVIDER_LATENCY + 7
    with pytest.raises(AttributeError):
        log2.NO_SUCH_LATENCY


@pytest.mark.parametrize("params", [{}, {"width": 17, "height": 9}, {"tag_width": 12},
                                    {"attr_frac": 10}, {"width": 1024, "height": 1024}])
def test_setup_stages_are_the_builder_s(params):
    """The set-up's two stages, measured: the triangle steps and the lane
    steps (three before the divider, seven after it), the same for every
    configuration; SETUP_LATENCY is their sum with the issue and the
    record register."""
    from hshade.hdl import divider, setup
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
    with pytest.raises(ParameterError, match="unknown unit 'nope'"):
        schedule("nope")
    assert set(SCHEDULED_UNITS) <= {u for u, _ in CASES}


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
    prints now (refresh them with ``python -m hshade.sim.schedule --docs``)."""
    text = (ROOT / doc).read_text()
    blocks = doc_blocks(text)
    assert blocks, f"{doc} has no schedule block"
    for unit, params, quoted in blocks:
        assert quoted == doc_block_text(unit, params), (
            f"{doc}: the schedule of {unit} {params} has changed; run "
            f"python -m hshade.sim.schedule --docs")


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
