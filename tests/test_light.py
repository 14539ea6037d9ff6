"""The light unit: RTL against model bit for bit, its rate and latency, its
multipliers, its corner cases, and the model against float64 Eq. 1.

The cosimulations take the whole test set of normals
(:func:`hshade.model.light.normal_set`: 10,264 normals over the sphere,
interpolated and degenerate) split across the eleven test configurations
(eight random, three named), each slice with every corner case added, with
random input gaps and output stalls, for each of the four builds
(``per_cycle`` x ``normalize``). ``-m slow`` runs every normal with every
configuration.
"""

import json

import numpy as np
import pytest
from amaranth.hdl import Fragment
from hypothesis import given, settings, strategies as st

from hshade.formats import NORMAL, DOT, COEF, INTENSITY, LightConfig
from hshade.hdl.arith import product_split
from hshade.hdl.light import CONFIG_LAYOUT, LightUnit
from hshade.model.light import (LightSetup, corner_normals, light, light_accuracy, light_ideal,
                                light_terms, normal_set, setup_normals,
                                setup_set)
from hshade.sim.engines.harness import cosim, run_stream

from unbuilt import unbuilt


TAG_WIDTH = 12
BUILDS = [pytest.param(pc, nz, id=f"{'per_cycle' if pc else 'shared'}-"
                                  f"{'normalize' if nz else 'plain'}")
          for pc in (False, True) for nz in (False, True)]


def light_case(normals, setup, *, seed=0, **params):
    """The unit, its input items, the model's outputs and the ``setup``
    coroutine that loads the configuration port."""
    dut = LightUnit(**params)
    normals = np.asarray(normals, np.int64)
    rgb, highlight = light(normals, setup, dut.cfg)
    tags = np.random.default_rng(seed).integers(0, 1 << max(1, dut.cfg.tag_width), len(normals))
    inputs, expected = [], []
    for n, c, h, t in zip(normals, rgb, highlight, tags):
        item = {"normal": [int(v) for v in n]}
        out = {"rgb": [int(v) for v in c], "highlight": int(h)}
        if dut.cfg.tag_width:
            item["tag"] = out["tag"] = int(t)
        inputs.append(item)
        expected.append(out)

    async def load_config(ctx):
        ctx.set(dut.setup, setup.port_value())
    return dut, inputs, expected, load_config


def run_light(normals, setup, *, name, seed=0, gap=0.25, stall=0.25, **params):
    dut, inputs, expected, load = light_case(normals, setup, seed=seed, **params)
    run = cosim(dut, inputs, expected, name=name, seed=seed, gap=gap, stall=stall, setup=load)
    return dut, run


def rgb_of(run):
    return np.array([o["rgb"] for o in run.outputs])


# -- bit-exact, RTL against model ---------------------------------------------

@pytest.mark.parametrize("per_cycle,normalize", BUILDS)
def test_rtl_matches_model(per_cycle, normalize):
    """Every test normal, split across the configurations, plus every corner
    case with every configuration: 10,264 + 11 x 36 = 10,660 items."""
    normals, setups = normal_set(), setup_set()
    assert len(normals) >= 10_000 and len(setups) >= 8 + 3
    assert len({s.exponent for s in setups} & {1, 128}) == 2
    total = 0
    for k, setup in enumerate(setups):
        part = np.concatenate([normals[k::len(setups)], setup_normals(corner_normals(), setup)])
        run_light(part, setup, name=f"light_{k}", seed=100 + k, per_cycle=per_cycle,
                  normalize=normalize, tag_width=TAG_WIDTH)
        total += len(part)
    assert total >= 10_000 + len(setups) * len(corner_normals())


@pytest.mark.slow
@pytest.mark.parametrize("per_cycle,normalize", BUILDS)
def test_rtl_matches_model_every_normal_every_setup(per_cycle, normalize):
    for k, setup in enumerate(setup_set()):
        run_light(setup_normals(normal_set(), setup), setup, name=f"light_all_{k}",
                  seed=200 + k, per_cycle=per_cycle, normalize=normalize, tag_width=TAG_WIDTH)


@pytest.mark.parametrize("normalize", [False, True])
def test_other_precision(normalize):
    """The log2/exp2 precision parameters reach the RTL and the model alike."""
    params = dict(table_size=16, log_frac=13, mant_frac=14, normalize=normalize)
    setup = setup_set()[1]
    # enough normals that the coarse tables change a colour in both builds
    normals = setup_normals(normal_set()[::23], setup)
    run_light(normals, setup, name="light_precision", seed=6, **params)
    coarse, _ = light(normals, setup, LightConfig(**params))
    assert not np.array_equal(coarse, light(normals, setup, LightConfig(normalize=normalize))[0])


def test_without_tag():
    """``tag_width=0`` leaves the field out of both payloads."""
    dut, run = run_light(normal_set()[::97], setup_set()[2], name="light_notag", seed=5)
    assert [name for name, _ in dut.i.payload.shape()] == ["normal"]
    assert [name for name, _ in dut.o.payload.shape()] == ["rgb", "highlight"]
    assert set(run.outputs[0]) == {"rgb", "highlight"}


# -- rate, latency, back-pressure ---------------------------------------------

@pytest.mark.parametrize("per_cycle,normalize", BUILDS)
def test_throughput_and_latency(per_cycle, normalize):
    """A continuous stream: one normal accepted and one result out every 2
    cycles (every cycle with ``per_cycle``), each after ``latency``."""
    count = 300
    dut, run = run_light(normal_set()[::31][:count], setup_set()[3], name="light_rate",
                         gap=0, stall=0, per_cycle=per_cycle, normalize=normalize,
                         tag_width=TAG_WIDTH)
    ii = dut.initiation_interval
    assert ii == (1 if per_cycle else 2)
    assert run.in_cycles == list(range(0, ii * count, ii))
    assert set(run.latencies) == {dut.latency}
    assert set(np.diff(run.out_cycles)) == {ii}
    assert run.cycles == dut.latency + ii * (count - 1) + 1


@pytest.mark.parametrize("normalize", [False, True])
def test_latency_does_not_depend_on_sharing(normalize):
    units = [LightUnit(per_cycle=pc, normalize=normalize) for pc in (False, True)]
    for unit in units:
        Fragment.get(unit, None)          # elaborated, as it would be in use
    assert units[0].latency == units[1].latency


@pytest.mark.parametrize("per_cycle", [False, True])
def test_heavy_stall_loses_and_duplicates_nothing(per_cycle):
    """Ready low 80% of the time: the same items, in order, none twice; the
    harness also fails if a stalled output changes."""
    dut, run = run_light(normal_set()[::53], setup_set()[4], name="light_stall", seed=9,
                         gap=0.1, stall=0.8, per_cycle=per_cycle, normalize=True,
                         tag_width=TAG_WIDTH)
    assert max(run.latencies) > dut.latency


def test_offered_on_the_odd_phase_waits_one_cycle():
    """A normal offered on the colour phase is taken on the next cycle."""
    setup = setup_set()[0]
    dut, inputs, expected, load = light_case(normal_set()[:40], setup)

    async def offset(ctx):
        await load(ctx)
        await ctx.tick()                  # now on phase 1
    run = cosim(dut, inputs, expected, name="light_phase", gap=0, stall=0, setup=offset)
    assert run.in_cycles == list(range(1, 80, 2))   # counted from the first offer


@pytest.mark.parametrize("per_cycle,normalize", BUILDS)
def test_stream_contract_formal(per_cycle, normalize):
    """The two-cycle handshake, proven (yosys-smtbmc, bounded from reset,
    every input, stall and configuration sequence of 24 cycles): a stalled
    output holds, nothing comes out that was not taken, and an item taken
    in the first cycles comes out once the output drains (a bound of 24
    covers latency + drain for those only; 44 took 4 to 14 minutes)."""
    from hshade.sim.flow.formal import prove, failures
    unit = LightUnit(per_cycle=per_cycle, normalize=normalize, tag_width=4)
    ok, log = prove(unit, drain=unit.latency, depth=24, name="light")
    assert ok, failures(log)


def test_no_output_without_input():
    run = run_stream(LightUnit(), [], name="light_idle")
    assert run.outputs == []


# -- corner cases, through the RTL, against independent expectations ----------

def _round_ambient(setup):
    amb = np.array(setup.ambient)
    return np.minimum((amb + (1 << 6)) >> 7, INTENSITY.raw_max)   # COEF to 8 bits, half up


def _with(setup, **changes):
    fields = {k: getattr(setup, k) for k in ("light", "half", "ambient", "diffuse", "specular",
                                              "exponent", "threshold")}
    fields.update(changes)
    return LightSetup(**fields)


@pytest.mark.parametrize("normalize", [False, True])
def test_corner_cases(normalize):
    """Zero normal and back-facing normals: ambient only; N.H <= 0: no
    specular term; an over-bright material saturates at 255; the H-test is
    N.H > T, strictly."""
    one = NORMAL.one
    L = (0, 0, one)
    H = NORMAL.quantize(np.array([0.6, 0.0, 0.8]))
    setup = LightSetup(light=L, half=H, ambient=(3000, 9000, 0), diffuse=(20000, 30000, 32768),
                       specular=(16000, 32767, 8000), exponent=8, threshold=20000)
    back = [[0, 0, 0], [0, 0, -one], [one, 0, -1], [one, 0, 0], [5000, 0, -20]]
    # L.N < 0 but N.H > 0 for the last two: still no specular term
    assert np.all(np.array(back)[3:] @ np.array(H) > 0)
    no_spec = [[-one, 0, 1000], [-12000, 0, 8000], [-16000, 300, 3000]]    # L.N > 0 >= N.H
    assert np.all(np.array(no_spec) @ np.array(H) <= 0)
    assert np.all(np.array(no_spec) @ np.array(L) > 0)
    _, run = run_light(back + no_spec, setup, name="light_corners", normalize=normalize)
    got = rgb_of(run)
    assert np.all(got[:len(back)] == _round_ambient(setup))
    # no specular: the same as with a black specular coefficient
    ref, _ = light(np.array(no_spec), _with(setup, specular=(0, 0, 0)),
                   LightConfig(normalize=normalize))
    assert np.array_equal(got[len(back):], ref)
    assert np.any(got[len(back):] > _round_ambient(setup))      # the diffuse term is there

    # saturation: ambient 1/2 plus a diffuse term near 2 facing the light
    bright = _with(setup, ambient=(COEF.one // 2,) * 3, diffuse=(COEF.raw_max,) * 3)
    assert np.all(_round_ambient(bright) < INTENSITY.raw_max)
    _, run = run_light([[0, 0, one], [2000, 100, one - 200]], bright, name="light_sat",
                       normalize=normalize)
    assert np.all(rgb_of(run) == INTENSITY.raw_max)

    # the H-test: N = (0, 0, z) with H = +z gives N.H = z * 2^14, compared
    # with T * 2^13 (both exact): highlight iff 2 z > T
    zs = [10000, 10000, 10001, 16384, 0]
    ts = [20000, 19999, 20000, 32768, 0]
    for z, t in zip(zs, ts):
        s = _with(setup, half=L, threshold=t)
        _, run = run_light([[0, 0, z]], s, name="light_htest", normalize=normalize)
        assert run.outputs[0]["highlight"] == int(2 * z > t), (z, t)


def test_normalize_zero_and_tiny_normals():
    """With ``normalize``, a normal whose N.N rounds to 0 in NORM_DOT
    (|N| below about 2^-11.5) is a zero normal: ambient only."""
    setup = setup_set()[0]
    normals = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 1], [-2, 3, 1], [0, 0, 4]])
    _, run = run_light(normals, setup, name="light_tiny", normalize=True)
    assert np.all(rgb_of(run) == _round_ambient(setup))


def test_normalize_does_not_depend_on_length():
    """With ``normalize``, N and N/2, N/4 light alike (to 1 LSB); without, a
    shorter normal is darker."""
    setup = setup_set()[1]            # n = 128
    base = normal_set()[:6144:3] // 8      # the same direction at lengths 1, 1/2, 1/4, 1/8
    cfg = LightConfig(normalize=True)
    full, _ = light(8 * base, setup, cfg)
    for s in (4, 2, 1):
        short, _ = light(s * base, setup, cfg)
        assert np.abs(short - full).max() <= 1
    plain = LightConfig()
    assert np.all(light(4 * base, setup, plain)[0] <= light(8 * base, setup, plain)[0])
    assert np.any(light(4 * base, setup, plain)[0] < light(8 * base, setup, plain)[0])


# -- multipliers --------------------------------------------------------------

def _multipliers(dut):
    """The ``$mul`` cells of the design as yosys reads it (Amaranth's
    builtin yosys, which has no ``opt``/``flatten``: the cells are Amaranth's
    own, one per ``*`` of the design): ``(a_width, b_width, signed,
    squarer)`` each, squarer meaning both operands are the same bits."""
    from amaranth.back import rtlil
    from amaranth._toolchain.yosys import find_yosys
    yosys = find_yosys(lambda ver: ver >= (0, 40))
    text = rtlil.convert(dut, name="light")
    netlist = json.loads(yosys.run(["-q", "-"], f"read_rtlil <<rtlil\n{text}\nrtlil\n"
                                                f"proc\nwrite_json -"))
    cells = []
    for module in netlist["modules"].values():
        for cell in module["cells"].values():
            if cell["type"] == "$mul":
                p, c = cell["parameters"], cell["connections"]
                cells.append((int(p["A_WIDTH"], 2), int(p["B_WIDTH"], 2),
                              bool(int(p["A_SIGNED"], 2)), c["A"] == c["B"]))
    return sorted(cells)


def _product(a_width, b_width):
    """The cells of an unsigned a x b product (hdl.arith.product_parts):
    one, or two when the narrower operand is split in halves."""
    half = product_split(a_width, b_width)
    if half is None:
        return [(a_width, b_width, False, False)]
    wide, narrow = max(a_width, b_width), min(a_width, b_width)
    return [(wide, half, False, False), (wide, narrow - half, False, False)]


def _interpolation(log2_cfg, exp2_cfg):
    """The interpolation multipliers (table slope times the remaining input
    bits) of one log2 and one exp2."""
    return (_product(log2_cfg.table.slope_width, log2_cfg.rem_bits),
            _product(exp2_cfg.table.slope_width, exp2_cfg.rem_bits))


@pytest.mark.parametrize("per_cycle,normalize", BUILDS)
def test_multiplier_count(per_cycle, normalize):
    """Six general multipliers (17 x 17 signed, shared by the dot and the
    colour products), or twelve per cycle (six 16 x 16 signed for the dot
    products, six 16 x 16 unsigned for the colour products). Besides them:
    the interpolation multipliers of the power unit's log2 and exp2 and its
    scaling by n (operands of at most n's width on one side); with
    ``normalize``, squarers for N.N and the interpolation multipliers of
    more log2 and exp2 units (two squarers, one more log2, no more exp2 when
    shared; three, two, one per cycle)."""
    dut = LightUnit(per_cycle=per_cycle, normalize=normalize)
    cfg = dut.cfg
    cells = _multipliers(dut)
    general = [c for c in cells if min(c[:2]) >= NORMAL.width and not c[3]]
    squarers = [c for c in cells if c[3]]
    if per_cycle:
        assert general == sorted([(16, 16, True, False)] * 6 + [(16, 16, False, False)] * 6)
    else:
        assert general == [(cfg.product_width, cfg.product_width, True, False)] * 6
    if normalize:
        # log2 of L.N, N.H, N.N; the diffuse and specular antilogs; N.N's
        # squarers. Shared, N.H and N.N take turns in one log2, the two
        # antilogs in one exp2, y^2 and z^2 in one squarer.
        log2, exp2 = _interpolation(cfg.norm_log2, cfg.norm_exp2)
        interpolation = log2 * (3 if per_cycle else 2) + exp2 * (2 if per_cycle else 1)
        assert squarers == [(NORMAL.width, NORMAL.width, True, True)] * (3 if per_cycle else 2)
    else:
        log2, exp2 = _interpolation(cfg.power.log2, cfg.power.exp2)
        interpolation = log2 + exp2
        assert squarers == []
    rest = list(cells)
    for c in general + squarers + interpolation:
        rest.remove(c)                                 # fails if one is missing
    # what is left is the power unit's n * log2 x, in one or more parts
    assert rest and all(min(c[:2]) <= cfg.n_width + 1 for c in rest)


# -- parameters ---------------------------------------------------------------

@pytest.mark.parametrize("params,error,message", [
    ({"per_cycle": 1}, TypeError, "per_cycle must be a bool, not 1"),
    ({"normalize": "yes"}, TypeError, "normalize must be a bool, not 'yes'"),
    ({"tag_width": -1}, ValueError, "tag_width must be from 0 to 256, not -1"),
    ({"tag_width": 2.0}, TypeError, "tag_width must be an integer, not 2.0"),
    ({"table_size": 48}, ValueError, "table_size must be a power of two, not 48"),
    ({"log_frac": 30}, ValueError, "log_frac must be from 13 to 20, not 30"),
    ({"log_frac": 12}, ValueError, "log_frac must be from 13 to 20, not 12"),
])
def test_bad_parameters(params, error, message):
    with unbuilt():
        with pytest.raises(error, match=message):
            LightUnit(**params)


def test_keyword_only():
    with unbuilt():
        with pytest.raises(TypeError):
            LightUnit(True)


@pytest.mark.parametrize("changes,message", [
    ({"exponent": 256}, "exponent must be from 0 to 255, not 256"),
    ({"light": (0, 0, 40000)}, "light: 40000 is out of the normal range"),
    ({"ambient": (1, 2)}, "ambient must have 3 components, not 2"),
    ({"threshold": -1}, "threshold: -1 is out of the dot range"),
])
def test_bad_setup(changes, message):
    with pytest.raises(ValueError, match=message):
        _with(setup_set()[0], **changes)


def test_config_port_holds_a_setup():
    assert CONFIG_LAYOUT.size == 6 * NORMAL.width + 9 * COEF.width + 8 + DOT.width
    const = CONFIG_LAYOUT.const(setup_set()[0].port_value())
    assert const.exponent == setup_set()[0].exponent


@pytest.mark.parametrize("params", [{"per_cycle": True, "normalize": True, "tag_width": 30},
                                    {"normalize": True, "tag_width": 1}])
def test_variants_lint_clean(params, tmp_path):
    from hshade.sim.cli import main
    from hshade.sim.flow.verilog import lint
    out = tmp_path / "light_variant.v"
    args = ["generate", "--unit", "light", "-o", str(out)]
    for key, value in params.items():
        args += ["--param", f"{key}={str(value).lower()}"]
    assert main(args) == 0
    ok, messages = lint(out, top="light_variant")
    assert ok, messages


# -- the model against float64 Eq. 1 ------------------------------------------

@pytest.mark.parametrize("normalize", [False, True])
def test_accuracy(normalize):
    """Within 2 LSB of the float64 Eq. 1 over the test set (measured: about
    0.56, of which 0.5 is the output's own rounding)."""
    figures = light_accuracy(normalize)
    assert figures["max_abs_err"] <= 2.0
    assert figures["max_abs_err"] < 0.75        # what it measures today; a regression guard
    assert figures["samples"] >= 3 * 10_000 * 8
    assert figures["normalize"] is normalize
    json.dumps(figures)


def test_normalized_accuracy_by_length():
    """With ``normalize``, within 1 LSB for every length from 1/32 to 2."""
    from hshade.model.light import _sphere
    setups = setup_set()
    for length in (1.9, 1.0, 0.5, 0.25, 1 / 8, 1 / 16, 1 / 32):
        normals = NORMAL.quantize(_sphere(2000) * length)
        for setup in setups:
            got, _ = light(normals, setup, LightConfig(normalize=True))
            ideal, _ = light_ideal(normals, setup, normalize=True)
            assert np.abs(got - ideal).max() <= 1.0, length


unit_vectors = st.tuples(*[st.floats(-1, 1)] * 3).filter(
    lambda v: 0.1 < np.linalg.norm(v)).map(lambda v: np.array(v) / np.linalg.norm(v))


@settings(max_examples=300, derandomize=True, deadline=None)
@given(normal=unit_vectors, light_dir=unit_vectors, shrink=st.floats(0.5, 1.0),
       n=st.integers(1, 128), coefs=st.lists(st.floats(0, 1.2), min_size=9, max_size=9),
       normalize=st.booleans())
def test_model_against_eq1(normal, light_dir, shrink, n, coefs, normalize):
    """Random geometry and materials: within 1 LSB of float64 Eq. 1."""
    view = np.array([0.0, 0.0, 1.0])
    h = light_dir + view
    if np.linalg.norm(h) < 0.1:
        return
    setup = LightSetup(light=NORMAL.quantize(light_dir),
                       half=NORMAL.quantize(h / np.linalg.norm(h)),
                       ambient=COEF.quantize(np.array(coefs[:3]) / 4),
                       diffuse=COEF.quantize(coefs[3:6]), specular=COEF.quantize(coefs[6:]),
                       exponent=n, threshold=DOT.quantize(0.9))
    normals = NORMAL.quantize(normal * (shrink if normalize else 1.0))[None]
    got, _ = light(normals, setup, LightConfig(normalize=normalize))
    ideal, _ = light_ideal(normals, setup, normalize=normalize)
    assert np.abs(got - ideal).max() <= 1.0


def test_terms_are_the_paper_s_stages():
    """The model's intermediates: exact dot products, DOT-clamped terms."""
    setup = setup_set()[0]
    normals = normal_set()[:500]
    t = light_terms(normals, setup)
    assert np.array_equal(t["ln"], normals @ np.array(setup.light))
    assert np.array_equal(t["back"], t["ln"] <= 0)
    assert np.all((t["diffuse_term"] >= 0) & (t["diffuse_term"] <= DOT.raw_max))
    assert np.all(t["specular_term"][t["back"]] == 0)


# -- L and H rounded to unit length; end to end against the float lighting ----

def _length_off(raw):
    """| |v| - 1 | of raw NORMAL vectors, in exact decimal arithmetic."""
    from decimal import Decimal, getcontext
    getcontext().prec = 40
    one = Decimal(NORMAL.one)
    return [abs((Decimal(int(x) ** 2 + int(y) ** 2 + int(z) ** 2)).sqrt() / one - 1)
            for x, y, z in np.atleast_2d(raw)]


def _named_unit_vectors():
    """The axes, the built-in scenes' L and H and the test lightings', and
    vectors with a component exactly on a rounding tie (k + 1/2 LSB)."""
    from hshade.model.light import float_lightings
    axes = np.concatenate([np.eye(3), -np.eye(3)])
    lights = [v for lighting in float_lightings() for v in (lighting.L, lighting.H)]
    half = 0.5 / NORMAL.one
    ties = []
    for k in (0, 1, 2, 4095, 11585):
        x = k / NORMAL.one + half
        for y in (0.0, half, 0.3):
            ties.append([x, y, np.sqrt(max(0.0, 1 - x * x - y * y))])
    return np.concatenate([axes, np.array(lights), np.array(ties)])


def test_unit_rounding_keeps_length_closest_to_one():
    """Among the eight floor/ceiling choices, the one whose length is
    closest to 1 (checked in 40-digit decimal arithmetic), in range, never
    farther than one LSB per component; of the candidates of equal length,
    the one nearest the float vector."""
    from itertools import product
    from hshade.formats import quantize_unit
    rng = np.random.default_rng(23)
    random = rng.normal(size=(3000, 3))
    vectors = np.concatenate([random / np.linalg.norm(random, axis=1, keepdims=True),
                              _named_unit_vectors()])
    got = quantize_unit(vectors)
    assert got.shape == vectors.shape and got.dtype == np.int64
    assert got.min() >= NORMAL.raw_min and got.max() <= NORMAL.raw_max
    scaled = vectors * NORMAL.one
    assert np.all(np.abs(got - scaled) < 1)
    for v, g in zip(scaled, got):
        cands = {tuple(int(np.clip(f(c), NORMAL.raw_min, NORMAL.raw_max)) for f, c in zip(fs, v))
                 for fs in product((np.floor, np.ceil), repeat=3)}
        offs = dict(zip(cands, _length_off(list(cands))))
        best = min(offs.values())
        assert offs[tuple(g)] == best
        ties = [c for c in cands if offs[c] == best]
        nearest = min(np.sum((np.array(c) - v) ** 2) for c in ties)
        assert np.sum((g - v) ** 2) == nearest


def test_unit_rounding_of_the_named_vectors():
    """Axes stay exact; a component on a tie goes the way that keeps the
    length; the default light's L comes out closer to unit length than
    per-component rounding leaves it, and no vector is farther from it."""
    from hshade.formats import quantize_unit
    from hshade.model.scene import Lighting
    assert quantize_unit(np.eye(3)).tolist() == (np.eye(3, dtype=int) * NORMAL.one).tolist()
    assert quantize_unit(-np.eye(3)).tolist() == (-np.eye(3, dtype=int) * NORMAL.one).tolist()
    assert quantize_unit([0.0, 0.5 / NORMAL.one, 1.0]).tolist() == [0, 0, NORMAL.one]
    L = Lighting().L
    assert quantize_unit(L).tolist() == [5742, 7383, 13452]
    assert _length_off(quantize_unit(L))[0] < 2e-7 < _length_off(NORMAL.quantize(L))[0]
    named = _named_unit_vectors()
    assert all(a <= b for a, b in zip(_length_off(quantize_unit(named)),
                                      _length_off(NORMAL.quantize(named))))
    with pytest.raises(ValueError, match="3 components"):
        quantize_unit([1.0, 0.0])


def test_from_lighting_rounds_l_and_h_to_unit_length():
    """The host's one rounding of L and H: ``from_lighting`` and the test
    configurations take it."""
    from hshade.formats import quantize_unit
    from hshade.model.light import float_lightings, lighting_set
    for lighting in float_lightings():
        setup = LightSetup.from_lighting(lighting)
        assert list(setup.light) == quantize_unit(lighting.L).tolist()
        assert list(setup.half) == quantize_unit(lighting.H).tolist()
    for lighting, setup in zip(lighting_set(), setup_set()):
        assert setup == LightSetup.from_lighting(lighting)


#: The largest error end to end (every test lighting and normal, n = 1..255)
#: as measured, and the largest n within 1 LSB (docs/light.md, "Accuracy").
FLOAT_BOUND = {True: (1.15, 204), False: (1.51, 94)}


@pytest.mark.parametrize("normalize", [True, False], ids=["normalize", "plain"])
def test_float_eq1_every_exponent(normalize):
    """The unit from the host's float lighting against float64 Eq. 1, for
    every n in 1..255: within the measured bound, and within 1 LSB up to
    the measured n (normalized: n <= 204, past the specified 128)."""
    from hshade.model.light import light_float_accuracy
    figures = light_float_accuracy(normalize)
    bound, within_to = FLOAT_BOUND[normalize]
    by_n = dict(zip(figures["exponents"], figures["max_abs_err_by_n"]))
    assert sorted(by_n) == list(range(1, 256))
    assert figures["max_abs_err"] <= bound
    assert max(v for n, v in by_n.items() if n <= within_to) <= 1.0
    assert by_n[within_to + 1] > 1.0           # the figure is measured, not a slack bound
    assert figures["gate_flips"] <= 2          # terminator normals whose gate L's rounding flips
    assert figures["samples"] >= 255 * 9 * 3 * 10_000
    json.dumps(figures)


def test_back_lit_gets_neither_term():
    """The gate of Eq. 1 as implemented: L.N <= 0 gets the ambient term
    only, even where N.H > 0, in the model, in its float reference, and
    not in Eq. 1 as printed (``gate=False``), which differs from it there
    by the specular term: ks (N.H)^n, up to 45 LSB for the default light at
    n = 1 (N in the terminator plane nearest H: N.H = sqrt(1 - (L.H)^2))."""
    from dataclasses import replace
    from hshade.model.light import eq1
    from hshade.model.scene import Lighting
    lighting = Lighting()
    L, H = np.asarray(lighting.L), np.asarray(lighting.H)
    # in the terminator plane, tilted towards H, just past it
    n = H - (H @ L) * L
    n = n / np.linalg.norm(n) - 1e-3 * L
    n = n / np.linalg.norm(n)
    normal = NORMAL.quantize(n)[None]
    setup = replace(LightSetup.from_lighting(lighting), exponent=1)
    t = light_terms(normal, setup, LightConfig(normalize=True))
    assert t["back"][0] and t["nh"][0] > 0
    assert t["specular_term"][0] == 0
    got, _ = light(normal, setup, LightConfig(normalize=True))
    ambient = [round(a * INTENSITY.one) for a in COEF.to_float(setup.ambient)]
    assert np.abs(got[0] - ambient).max() <= 1
    ln, nh = np.array([n @ L]), np.array([n @ H])
    gated = eq1(ln, nh, lighting.ambient, lighting.diffuse, lighting.specular, 1)
    printed = eq1(ln, nh, lighting.ambient, lighting.diffuse, lighting.specular, 1, gate=False)
    assert np.abs(got[0] - gated[0]).max() <= 1
    assert np.allclose(printed[0] - gated[0], np.array(lighting.specular) * nh * INTENSITY.one)
    assert abs(nh[0] - np.sqrt(1 - (L @ H) ** 2)) < 1e-3
    assert 45 < (printed - gated).max() < 46
