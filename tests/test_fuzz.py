"""Fuzzing the command line's rule (tests/test_cli.py): mutated scene files
and mutated flag values, each run through :func:`hshade.sim.cli.main` in this
process.

The rule: exit 0 and the output written, or exit 2 with one line on stderr
naming the file or flag, nothing on stdout and no output file; anything
else, a warning included, fails. Scene files are rendered for real (the
model engine, at 16 x 16, a cube or a tetrahedron); for flags, the command's
work is a stub that records it was called, so the test also shows that the
checks come before the work.

Each test runs a fixed sequence of examples in CI, and many more under
``slow`` (``make test-slow``).
"""

import copy
import dataclasses
import json
import math
import os
import tempfile
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings, strategies as st

from hshade.sim.cli import VERILOG_KEYWORDS
from test_cli import assert_refused, run_cli


CI = settings(derandomize=True, deadline=None, database=None, max_examples=200,
              suppress_health_check=[HealthCheck.too_slow])
MANY = settings(CI, max_examples=5000)

MODES = ["flat", "gouraud", "phong", "htest", "adaptive"]


# -- scene files ---------------------------------------------------------------

BASE_SCENE = {
    "primitive": "cube",
    "size": 32,
    "camera": {"azimuth": 30, "elevation": 20, "fill": 0.9},
    "light": {"direction": [0.35, 0.45, 0.82], "color": [1.0, 1.0, 1.0],
              "ambient": [0.1, 0.1, 0.1]},
    "material": {"ambient": [0.8, 0.6, 0.5], "diffuse": [0.7, 0.45, 0.3],
                 "specular": [0.6, 0.6, 0.6], "shininess": 32, "threshold": 0.9},
}
TABLES = ["camera", "light", "material"]
MESH_NAMES = ["m.obj", "m.stl", "m.ply", "m.off", "m.txt"]


@dataclasses.dataclass(frozen=True)
class Deep:
    """A list nested ``depth`` deep, written out by the serializers below
    (the json module itself would not write one past its recursion limit)."""
    depth: int


def _tetrahedron_files():
    import trimesh
    mesh = trimesh.Trimesh(vertices=[[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]],
                           faces=[[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    files = {}
    for name in MESH_NAMES[:4]:
        data = mesh.export(file_type=name.split(".")[1])
        files[name] = data.encode() if isinstance(data, str) else data
    return files


GOOD_MESHES = _tetrahedron_files()

special_floats = st.sampled_from([0.0, -0.0, 1.0, 0.5, 1e-200, 1e-320, 1e300, -1e300, 1e13,
                                  math.nan, math.inf, -math.inf])
numbers = st.one_of(st.integers(-2, 300), st.integers(), st.floats(), special_floats)
leaves = st.one_of(numbers, st.booleans(), st.none(), st.text(max_size=8),
                   st.sampled_from(["cube", "teapot", "", "m.obj", "m.stl", "missing.obj"]))
values = st.one_of(
    st.recursive(leaves, lambda kids: st.lists(kids, max_size=4)
                 | st.dictionaries(st.text(max_size=6), kids, max_size=3), max_leaves=8),
    st.lists(numbers, min_size=3, max_size=3),
    st.integers(1, 5000).map(Deep))


def _vectors(lo, hi):
    return st.lists(st.floats(lo, hi), min_size=3, max_size=3)


#: In-range values of the scene fields, so that a mutation is often good.
GOOD_VALUES = {
    "size": st.integers(1, 2048), "azimuth": st.floats(-360, 360),
    "elevation": st.floats(-90, 90), "fill": st.floats(0.05, 4.0),
    "direction": _vectors(-1e6, 1e6), "color": _vectors(0, 1), "ambient": _vectors(0, 1),
    "diffuse": _vectors(0, 1), "specular": _vectors(0, 1), "shininess": st.integers(1, 128),
    "threshold": st.floats(0, 1), "primitive": st.just("cube"),
    "mesh": st.sampled_from(MESH_NAMES),
}


def to_json(value):
    if isinstance(value, Deep):
        return "[" * value.depth + "]" * value.depth
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(k)}: {to_json(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(to_json(v) for v in value) + "]"
    return json.dumps(value)          # NaN and Infinity as the json module writes them


def _toml_string(text):
    """A TOML basic string (JSON's escapes, but not its surrogate pairs,
    which TOML refuses)."""
    return json.dumps(text, ensure_ascii=False)


def _toml_value(value):
    if isinstance(value, Deep):
        return "[" * value.depth + "]" * value.depth
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml_string(k)} = {_toml_value(v)}"
                               for k, v in value.items() if v is not None) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value if v is not None) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else repr(value)      # inf and -inf as TOML has them
    return _toml_string(value) if isinstance(value, str) else str(value)


def to_toml(scene):
    """TOML has no null: a None is left out, as a missing key."""
    if not isinstance(scene, dict):
        return f"top = {_toml_value(scene)}\n"
    return "".join(f"{_toml_string(k)} = {_toml_value(v)}\n" for k, v in scene.items()
                   if v is not None)


def rarely(one_in):
    """True about once in ``one_in`` draws (the first of sampled_from's
    choices is the one it favours)."""
    return st.sampled_from([False] * (one_in - 1) + [True])


@st.composite
def mutated_scenes(draw):
    scene = copy.deepcopy(BASE_SCENE)
    if draw(st.booleans()):
        del scene["primitive"]
        scene["mesh"] = draw(st.sampled_from(MESH_NAMES + ["missing.obj"]))
    for _ in range(draw(st.integers(0, 3))):
        table = draw(st.sampled_from([None] + TABLES))
        target = scene if table is None else scene.get(table)
        if not isinstance(target, dict):
            continue
        known = list(target) + ["size", "mesh", "primitive", "colour"]
        key = draw(st.text(max_size=6) if draw(rarely(4)) else st.sampled_from(known))
        if draw(rarely(4)):
            target.pop(key, None)
        elif key in GOOD_VALUES and draw(st.booleans()):
            target[key] = draw(GOOD_VALUES[key])
        else:
            target[key] = draw(values)
    if draw(rarely(30)):
        scene = draw(values)
    return scene


@st.composite
def mesh_files(draw, name):
    """A mesh file: one trimesh wrote, cut short, random bytes, empty, or an
    OBJ of drawn vertices and faces (degenerate, huge, NaN, bad indices)."""
    good = GOOD_MESHES.get(name, b"")
    kind = draw(st.sampled_from(["good", "cut", "random", "empty", "obj"]))
    if kind == "good":
        data = good
    elif kind == "cut":
        data = good[:draw(st.integers(0, max(0, len(good) - 1)))]
    elif kind == "random":
        data = draw(st.binary(max_size=300))
    elif kind == "empty":
        data = b""
    else:
        coord = st.one_of(st.floats(-10, 10), special_floats)
        vertices = draw(st.lists(st.tuples(coord, coord, coord), max_size=6))
        index = st.integers(-8, 8)
        faces = draw(st.lists(st.tuples(index, index, index), max_size=4))
        lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in vertices]
        lines += [f"f {a} {b} {c}" for a, b, c in faces]
        data = ("\n".join(lines) + "\n").encode()
    return name, data


@st.composite
def scene_cases(draw):
    scene = draw(mutated_scenes())
    fmt = draw(st.sampled_from(["json", "toml"]))
    text = to_json(scene) if fmt == "json" else to_toml(scene)
    if draw(rarely(10)):                         # a corrupted file
        at = draw(st.integers(0, len(text)))
        text = text[:at] + draw(st.text(max_size=3)) + text[at + draw(st.integers(0, 3)):]
    mesh = scene.get("mesh") if isinstance(scene, dict) else None
    name = mesh if mesh in MESH_NAMES else draw(st.sampled_from(MESH_NAMES))
    return SimpleNamespace(fmt=fmt, text=text, mesh=draw(mesh_files(name)),
                           mode=draw(st.sampled_from(MODES)))


def check_scene_case(case):
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, f"scene.{case.fmt}")
        with open(path, "w", encoding="utf-8") as f:
            f.write(case.text)
        mesh_name, mesh_data = case.mesh
        with open(os.path.join(folder, mesh_name), "wb") as f:
            f.write(mesh_data)
        png = os.path.join(folder, "out.png")
        result = run_cli("render", "--scene", path, "--mode", case.mode, "--size", "16",
                         "-o", png)
        code, out, err = result
        event(f"exit {code}")          # in --hypothesis-show-statistics
        if code == 0:
            assert err == "" and os.path.isfile(png)
        else:
            assert_refused(result, f"{path}")
            assert not os.path.exists(png)


@CI
@given(case=scene_cases())
def test_scene_files(case):
    check_scene_case(case)


@pytest.mark.slow
@MANY
@given(case=scene_cases())
def test_scene_files_many(case):
    check_scene_case(case)


# -- flag values ---------------------------------------------------------------

number_texts = st.one_of(
    st.sampled_from(["nan", "-nan", "inf", "-inf", "1e309", "-1", "0", "1", "2", "8", "9",
                     "16", "64", "100", "1000", "1001", "1024", "1025", "abc", "", "0x10",
                     "1.5", " 5", "1_0", "-0", "68.9", "2147483647", "2147483648"]),
    st.integers(-3000, 3000).map(str),
    st.floats().map(repr),
    st.text(max_size=5))


def flag_values(good):
    """Text for a flag: from ``good`` (in range) half of the time."""
    return st.one_of(good.map(str), number_texts)


def _int(text):
    """What argparse's ``type=int`` reads, or None where it refuses."""
    try:
        return int(text)
    except ValueError:
        return None


def _float(text):
    try:
        return float(text)
    except ValueError:
        return None


def _int_ok(text, lo, hi):
    value = _int(text)
    return value is not None and lo <= value <= hi


def _mhz_ok(text):
    value = _float(text)
    return value is not None and math.isfinite(value) and 0 < value <= 1000


class Work:
    """A stub for a command's work: records its calls, returns ``result``."""
    def __init__(self, result=None):
        self.calls, self.result = [], result

    def __call__(self, *args, **kwargs):
        self.calls.append((args, kwargs))
        return self.result(*args, **kwargs) if callable(self.result) else self.result


def check_flags(argv, bad, work, outputs=()):
    """``bad``: the flags whose values the checks must refuse (empty: the
    command must run). A refusal names one of them, and comes before the
    work; a run reaches it."""
    result = run_cli(*argv)
    code, out, err = result
    event(f"exit {code}")
    if bad:
        assert_refused(result)
        assert any(flag in err for flag in bad), (bad, err)
        assert not work.calls
        assert not any(os.path.exists(p) for p in outputs)
    else:
        assert code == 0, err
        assert work.calls


@st.composite
def output_paths(draw, folder, name):
    """(path, good): a file in ``folder``, or one that could never be
    written."""
    kind = draw(st.sampled_from(["good"] * 3 + ["missing folder", "folder", "trailing", ""]))
    path = {"good": os.path.join(folder, name),
            "missing folder": os.path.join(folder, "missing", name),
            "folder": folder,
            "trailing": os.path.join(folder, "new") + os.sep,
            "": ""}[kind]
    return path, kind == "good"


def _int_flag(draw, argv, bad, flag, lo, hi):
    """Maybe ``flag`` with a drawn value (good ones from lo..hi); adds it
    to ``bad`` unless the value is good."""
    if draw(st.booleans()):
        text = draw(flag_values(st.integers(lo, hi)))
        argv.append(f"{flag}={text}")
        if not _int_ok(text, lo, hi):
            bad.append(flag)


def _sides_of(text):
    """``N`` or ``WxH`` as the command line reads it: (W, H), or None."""
    parts = text.lower().split("x")
    if len(parts) > 2:
        return None
    sides = [_int(part) for part in parts]
    return None if None in sides else (sides[0], sides[-1])


def _sides_flag(draw, argv, bad, flag, lo, hi, *, square=False, none_ok=None):
    """Maybe ``flag`` with ``N`` or ``WxH`` (good sides lo..hi; only square
    ones if ``square``; ``none`` good if ``none_ok``, which is None when
    ``none`` is not drawn); adds it to ``bad`` unless it is good."""
    if not draw(st.booleans()):
        return
    good = st.one_of(st.integers(lo, hi).map(str),
                     st.tuples(st.integers(lo, hi), st.integers(lo, hi)).map(
                         lambda s: f"{s[0]}x{s[1]}"))
    texts = [flag_values(good), number_texts.map(lambda t: f"{t}x64")]
    if none_ok is not None:
        texts.append(st.just("none"))
    text = draw(st.one_of(*texts))
    argv.append(f"{flag}={text}")
    if text == "none":
        ok = none_ok
    else:
        sides = _sides_of(text)
        ok = (sides is not None and all(lo <= v <= hi for v in sides)
              and not (square and sides[0] != sides[1]))
    if not ok:
        bad.append(flag)


def _size(draw, argv, bad, *, square=False):
    """Maybe a --size flag; adds it to ``bad`` unless it is good."""
    _sides_flag(draw, argv, bad, "--size", 1, 2048, square=square)


def _tile(draw, argv, bad, engine):
    """Maybe a --tile flag; ``none`` goes with the model engine only."""
    _sides_flag(draw, argv, bad, "--tile", 1, 1024, none_ok=engine == "model")


def _fake_frame(*args, **kwargs):
    return SimpleNamespace(rgb=np.zeros((16, 16, 3), np.uint8), fragments=[],
                           phong_polygons=0, polygons=0, polygons_sent=0, tiles=None)


def check_render_flags(data):
    with tempfile.TemporaryDirectory() as folder, pytest.MonkeyPatch.context() as mp:
        work = Work(_fake_frame)
        mp.setattr("hshade.sim.render.run_frame", work)
        engine = data.draw(st.sampled_from(["model", "rtl", "verilator"]))
        argv, bad = ["render", "--scene", "cube", "--mode", data.draw(st.sampled_from(MODES)),
                     f"--engine={engine}"], []
        _size(data.draw, argv, bad)
        _tile(data.draw, argv, bad, engine)
        _int_flag(data.draw, argv, bad, "--scale", 1, 8)
        vcd = None
        if data.draw(st.booleans()):
            vcd, good = data.draw(output_paths(folder, "run.vcd"))
            argv.append(f"--vcd={vcd}")
            if engine != "rtl" or not good:
                bad.append("--vcd")
        png, good = data.draw(output_paths(folder, "out.png"))
        argv += ["-o", png]
        if not good:
            bad.append("-o")
        check_flags(argv, bad, work, [p for p in (png, vcd) if p and not os.path.isdir(p)])
        if not bad:
            assert os.path.isfile(png)


def _fake_report(scene, mode, engine, *, size, tile, clock_mhz, progress, subpixel_bits=None,
                 build=None):
    hz = clock_mhz * 1e6
    return {"scene": scene, "mode": mode, "engine": engine, "size": size or 64,
            "width": 64, "height": 64, "tile": list(tile), "tiles": 1, "triangles": 12,
            "pieces": 12, "triangles_sent": 12, "frame_cycles": 200, "readout_cycles": 100,
            "polygons": [], "total_cycles": 100, "pixels": 10, "cycles_per_pixel": 10.0,
            "steady_cycles_per_pixel": None, "build": {"pixel_interval": 2, "light_units": 2},
            "phong_polygons": 0, "clock_mhz": clock_mhz, "polygons_per_s": 12 * hz / 100,
            "pixels_per_s": 10 * hz / 100, "frames_per_s": hz / 200, "status": {}}


def check_report_flags(data):
    with pytest.MonkeyPatch.context() as mp:
        work = Work(_fake_report)
        mp.setattr("hshade.sim.render.report", work)
        engine = data.draw(st.sampled_from(['rtl', 'verilator']))
        argv, bad = ["report", "--scene", "cube", "--mode", data.draw(st.sampled_from(MODES)),
                     f"--engine={engine}"], []
        if data.draw(st.booleans()):
            argv.append("--json")
        _size(data.draw, argv, bad)
        _tile(data.draw, argv, bad, engine)
        if data.draw(st.booleans()):
            text = data.draw(flag_values(st.floats(1e-3, 1000)))
            argv.append(f"--clock={text}")
            if not _mhz_ok(text):
                bad.append("--clock")
        check_flags(argv, bad, work)


def _fake_bench(scene, mode, size, runs):
    return {"scene": scene, "size": size, "mode": mode, "cycles": 1, "fragments": 1,
            "pysim_cycles_per_s": 1.0, "verilator_cycles_per_s": 2.0, "speedup": 2.0,
            "model_pixels_per_s": 1.0}


def check_bench_flags(data):
    with pytest.MonkeyPatch.context() as mp:
        work = Work(_fake_bench)
        mp.setattr("hshade.sim.studies.bench.bench_sim", work)
        argv, bad = ["bench", "sim"], []
        _size(data.draw, argv, bad)
        _int_flag(data.draw, argv, bad, "--runs", 1, 100)
        check_flags(argv, bad, work)


def check_quality_flags(data):
    with tempfile.TemporaryDirectory() as folder, pytest.MonkeyPatch.context() as mp:
        work = Work({"size": 16, "scenes": {}, "normalize_off": {}, "sweeps": {},
                     "adaptive_sweeps": {}, "adaptive_bound": {}, "untuned": [],
                     "diffuse_limit_lsb": 6.3333})
        mp.setattr("hshade.model.quality.quality_report", work)
        mp.setattr("hshade.model.quality.plot_sweeps",
                   lambda sweeps, path, adaptive=None, scenes=None: open(path, "wb").close())
        argv, bad = ["quality", "--json"], []
        _size(data.draw, argv, bad, square=True)
        plot = None
        if data.draw(st.booleans()):
            plot, good = data.draw(output_paths(folder, "plot.png"))
            argv.append(f"--plot={plot}")
            if not good:
                bad.append("--plot")
        check_flags(argv, bad, work, [plot] if plot and not os.path.isdir(plot) else [])


def _fake_synthesize(unit, *, device, **kwargs):
    return {"device": device, "fmax_mhz": 1.0, "lut4": 1, "ff": 1, "dsp": 0, "bram": 0,
            "lut_multipliers": 0}


def check_synth_flags(data):
    with tempfile.TemporaryDirectory() as folder, pytest.MonkeyPatch.context() as mp:
        work = Work(_fake_synthesize)
        mp.setattr("hshade.sim.flow.synth.synthesize", work)
        mp.setattr("hshade.sim.flow.synth.check_tools", lambda device: None)
        mp.setattr("hshade.sim.flow.units.build_unit", lambda name, params: name)
        device = data.draw(st.sampled_from(["ecp5-25k", "ecp5-45k", "ice40-up5k"]))
        argv, bad = ["synth", "--unit", "log2", f"--device={device}", "--json"], []
        checks = {  # flag: (its check, good values)
            "--freq": (_mhz_ok, st.floats(1e-3, 1000)),
            "--seed": (lambda t: _int_ok(t, 0, 2 ** 31 - 1), st.integers(0, 2 ** 31 - 1)),
            "--lut-mul-width": (lambda t: _int_ok(t, 0, 64), st.integers(0, 64)),
            "--timeout": (lambda t: (_float(t) is not None and math.isfinite(_float(t))
                                     and _float(t) >= 0), st.floats(0, 1e6)),
        }
        for flag, (ok, good) in checks.items():
            if data.draw(st.booleans()):
                text = data.draw(flag_values(good))
                argv.append(f"{flag}={text}")
                if not ok(text):
                    bad.append(flag)
        if data.draw(st.booleans()):
            argv.append(f"--dsp-registers={data.draw(st.sampled_from(['all', 'none']))}")
            if device == "ice40-up5k":
                bad.append("--dsp-registers")
        keep = data.draw(st.sampled_from([None, "new", "folder", "file"]))
        if keep:
            path = {"new": os.path.join(folder, "build"), "folder": folder,
                    "file": __file__}[keep]
            argv.append(f"--keep={path}")
            if keep == "file":
                bad.append("--keep")
        check_flags(argv, bad, work)


PARAM_KEYS = ["width", "height", "frac_bits", "log_frac", "table_size", "guard_bits",
              "in_width", "in_frac", "out_width", "out_frac", "mant_frac", "a_width",
              "b_width", "quot_frac", "max_exponent", "per_cycle", "normalize", "tag_width",
              "clear_rgb", "count_width", "bogus"]
param_values = st.one_of(st.integers(-3, 40).map(str),
                         st.sampled_from(["true", "false", "abc", "nan", "1e309", "0x10", "",
                                          "2048"]))


def _no_verilog(component, *, name):
    """Stands for the Verilog writer (and its Yosys run). The unit is not
    elaborated, so it is told not to warn that it was never used (the
    attribute Amaranth's own excepthook sets for the same reason)."""
    component._MustUse__silence = True
    return f"// {name}\n"


def check_generate_flags(data):
    """No oracle for the units' parameters here (their constructors own
    those checks): the rule alone, and the name and path checks. (Not the
    shading module: its constructor builds its blocks, each of which would
    warn, unelaborated.)"""
    import re
    with tempfile.TemporaryDirectory() as folder, pytest.MonkeyPatch.context() as mp:
        work = Work(_no_verilog)
        mp.setattr("hshade.sim.flow.verilog.to_verilog", work)
        unit = data.draw(st.sampled_from(["log2", "exp2", "divider", "power", "light", "raster",
                                          "depth"]))
        out, good = data.draw(output_paths(folder, "unit.v"))
        argv, bad = ["generate", f"--unit={unit}", "-o", out], [] if good else ["-o"]
        params = data.draw(st.lists(st.tuples(st.sampled_from(PARAM_KEYS), param_values),
                                    max_size=3))
        for key, value in params:
            argv.append(f"--param={key}={value}")
        if data.draw(st.booleans()):
            name = data.draw(st.one_of(st.sampled_from(["top", "module", "x$y", "$x", "9a"]),
                                       st.text(max_size=6)))
            argv.append(f"--name={name}")
            if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_$]*", name) or name in VERILOG_KEYWORDS:
                bad.append("--name")
        if bad or not params:
            check_flags(argv, bad, work, [out] if out and not os.path.isdir(out) else [])
            return
        # with parameters, a refusal is the unit's: it names a parameter
        result = run_cli(*argv)
        code, _, err = result
        event(f"exit {code}")
        if code == 0:
            assert os.path.isfile(out) and work.calls
        else:
            assert_refused(result)
            assert any(key in err for key, _ in params) or "--param" in err, err
            assert not work.calls and not os.path.exists(out)


def _fuzzed(check, how):
    """A test running ``check`` on the examples ``how`` gives."""
    @how
    @given(data=st.data())
    def test(data):
        check(data)
    test.__doc__ = check.__doc__
    return test


test_render_flags = _fuzzed(check_render_flags, CI)
test_report_flags = _fuzzed(check_report_flags, CI)
test_bench_flags = _fuzzed(check_bench_flags, CI)
test_quality_flags = _fuzzed(check_quality_flags, CI)
test_synth_flags = _fuzzed(check_synth_flags, CI)
test_generate_flags = _fuzzed(check_generate_flags, CI)

test_render_flags_many = pytest.mark.slow(_fuzzed(check_render_flags, MANY))
test_report_flags_many = pytest.mark.slow(_fuzzed(check_report_flags, MANY))
test_bench_flags_many = pytest.mark.slow(_fuzzed(check_bench_flags, MANY))
test_quality_flags_many = pytest.mark.slow(_fuzzed(check_quality_flags, MANY))
test_synth_flags_many = pytest.mark.slow(_fuzzed(check_synth_flags, MANY))
test_generate_flags_many = pytest.mark.slow(_fuzzed(check_generate_flags, MANY))
