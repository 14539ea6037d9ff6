"""The word interface (hdl/axis.py): the command deframer and the word
serializer each at their own boundary, with gaps and stalls; the host's
packing (sim/host/words.py); the AXI4-Stream top against the model on a small
scene in two modes, with random gaps on the command port and random tready
pauses on both outputs; corrupted headers and misplaced tlast; parameter
checks; and the top's Verilog, lint-clean, with the AXI4-Stream port
names."""

import random
import re

import pytest
from amaranth.hdl import unsigned
from amaranth.lib.data import ArrayLayout, StructLayout

from hshade.hdl.axis import (BODY_WORDS, HEADER_MAGIC, TDATA_WIDTHS, AxiStreamShader,
                             CommandDeframer, DeframeError, WordSerializer, words_of)
from hshade.hdl.shader import COMMAND_LAYOUT, Op
from hshade.model.shader import OP_CLEAR, OP_READ_OUT, shade, triangle_command
from hshade.formats import ShaderConfig
from hshade.sim.engines.harness import CosimMismatch, cosim, pack, run_stream, unpack
from hshade.sim.render import prepare, prepare_tiles
from hshade.sim.flow.verilog import lint, to_verilog
from hshade.sim.host.words import from_words, header_word, item_words, to_beats, to_words
from hshade.sim.engines.axis_sim import run_axis

from unbuilt import unbuilt

SIZE = 16
CLEAR = {"op": OP_CLEAR, "body": {"clear": {"x": 0, "y": 0}}}
READ_OUT = {"op": OP_READ_OUT, "body": {"read_out": {"clear": 0}}}


def scene(mode, triangles=8):
    """CONFIG, CLEAR, the first ``triangles`` triangles of square10 on a
    16 x 16 module, READ_OUT."""
    _, _, commands = prepare("square10", mode, SIZE)
    return [commands[0], CLEAR] + commands[1:1 + triangles] + [READ_OUT]


def as_output(command):
    """``command`` as the deframer's ``o`` gives it: its bits unpacked
    (both members of the body union, from the same bits)."""
    return unpack(COMMAND_LAYOUT, pack(COMMAND_LAYOUT, command))


def beats_in(beats):
    return [{"data": w, "last": last} for w, last in beats]


# -- the host's packing ------------------------------------------------------

def test_words_per_command():
    """The lengths come from the layouts: 9 body words of CONFIG (264 bits),
    10 of TRIANGLE (314), 1 of CLEAR (the tile's origin, 22 bits) and 1 of
    READ_OUT (whether it clears)."""
    assert BODY_WORDS == {Op.CONFIG: 9, Op.TRIANGLE: 10, Op.CLEAR: 1, Op.READ_OUT: 1}
    commands = scene("phong", 2)
    assert [len(to_words([c])) for c in commands] == [10, 2, 11, 11, 2]
    head = header_word(Op.TRIANGLE)
    assert head == (HEADER_MAGIC << 16) | (10 << 8) | 1


def test_from_words_inverts_to_words():
    commands = scene("htest", 4)
    assert from_words(to_words(commands)) == commands
    words = to_words(commands)
    with pytest.raises(ValueError, match=r"^word 10 \(0x[0-9a-f]{8}\) is not a command header"):
        from_words(words[:10] + [words[10] ^ (1 << 20)] + words[11:])
    with pytest.raises(ValueError, match="ends inside a TRIANGLE"):
        from_words(words[:15])


def test_every_engine_takes_the_words():
    """The words of a frame are what the model (through ``from_words``) and
    both engines of the whole module take: the same runs as from the
    command payloads."""
    from hshade.hdl.shader import ShadingModule
    from hshade.sim.engines.shader_sim import run_shader
    from hshade.sim.engines.verilator_shader import run_verilated_shader
    commands = scene("gouraud", triangles=4)
    words = to_words(commands)
    assert shade(from_words(words), ShaderConfig(width=SIZE, height=SIZE)).fragments == \
        shade(commands, ShaderConfig(width=SIZE, height=SIZE)).fragments
    rtl = run_shader(ShadingModule(width=SIZE, height=SIZE), words, stall=0.2, seed=3)
    assert rtl.fragments == run_shader(ShadingModule(width=SIZE, height=SIZE), commands,
                                       stall=0.2, seed=3).fragments
    vl = run_verilated_shader(words, width=SIZE, height=SIZE, stall=0.2, seed=3)
    assert vl.fragments == rtl.fragments and vl.frames == rtl.frames


def test_to_beats_tlast():
    commands = scene("flat", 2)
    per_command = to_beats(commands)
    assert [k for k, (_, last) in enumerate(per_command) if last] == [9, 11, 22, 33, 35]
    assert [k for k, (_, last) in enumerate(to_beats(commands, tlast="stream")) if last] == [35]
    with pytest.raises(ValueError, match="tlast must be one of command, stream, not 'x'"):
        to_beats(commands, tlast="x")


# -- the deframer at its boundary --------------------------------------------

def random_commands(count, seed):
    """Commands of every op, triangles with random fields in range."""
    rng = random.Random(seed)
    _, _, base = prepare("sphere", "phong", SIZE)
    out = []
    for _ in range(count):
        op = rng.choice(list(Op))
        if op == Op.CONFIG:
            out.append(base[0])
        elif op == Op.TRIANGLE:
            out.append(triangle_command(
                [(rng.randint(-2048, 2047), rng.randint(-2048, 2047)) for _ in range(3)],
                [rng.randint(0, 65535) for _ in range(3)],
                [[rng.randint(-32768, 32767) for _ in range(3)] for _ in range(3)],
                [rng.randint(-32768, 32767) for _ in range(3)], rng.randint(0, 3)))
        else:
            out.append({"op": op.value, "body": {}})
    return out


def deframe(beats, *, n_outputs, gap=0.3, stall=0.3, seed=0, name="deframer"):
    """``beats`` through a :class:`CommandDeframer`: its run, with
    ``finish`` the error count and the last error."""
    dut = CommandDeframer()

    async def finish(ctx):
        return ctx.get(dut.errors), DeframeError(ctx.get(dut.error))
    return run_stream(dut, beats_in(beats), gap=gap, stall=stall, seed=seed, name=name,
                      n_outputs=n_outputs, extra_cycles=20, finish=finish)


@pytest.mark.parametrize("tlast", ["command", "stream"])
@pytest.mark.parametrize("seed", [1, 2])
def test_deframer_commands(tlast, seed):
    commands = random_commands(40, seed)
    run = deframe(to_beats(commands, tlast=tlast), n_outputs=len(commands), seed=seed)
    assert run.outputs == [as_output(c) for c in commands]
    assert run.finish == (0, DeframeError.NONE)


def test_deframer_full_rate():
    """With no gap and no stall a word is taken on every cycle."""
    commands = random_commands(30, 3)
    beats = to_beats(commands)
    run = deframe(beats, n_outputs=len(commands), gap=0, stall=0)
    assert run.in_cycles == list(range(len(beats)))
    assert run.outputs == [as_output(c) for c in commands]


def _bad_cases():
    """(name, beats, commands that come out, errors, last error): each bad
    packet between two good commands."""
    tri, clear = random_commands(1, 5)[0], CLEAR
    while tri["op"] != Op.TRIANGLE.value:
        tri = random_commands(1, random.randrange(1000))[0]
    good = to_beats([tri])
    words = [w for w, _ in good]
    head = words[0]
    cases = {
        # a bad header: it and its packet up to tlast are dropped
        "magic": [(head ^ (1 << 31), 0)] + good[1:],
        "reserved": [(head | (1 << 5), 0)] + good[1:],
        "length": [(header_word(Op.TRIANGLE, 9), 0)] + good[1:],
        "length_clear": [(header_word(Op.CLEAR, 2), 0), (0, 0), (0, 1)],
        "bad_header_with_tlast": [(head ^ 0xFFFF0000, 1)],
        # tlast inside a command: the partial command is dropped
        "short": [(w, int(k == 4)) for k, w in enumerate(words[:5])],
        "short_header": [(head, 1)],
    }
    kinds = {"magic": DeframeError.MAGIC, "reserved": DeframeError.MAGIC,
             "length": DeframeError.LENGTH, "length_clear": DeframeError.LENGTH,
             "bad_header_with_tlast": DeframeError.MAGIC, "short": DeframeError.SHORT,
             "short_header": DeframeError.SHORT}
    return {name: (to_beats([clear]) + bad + good + to_beats([clear]), [clear, tri, clear],
                   kinds[name]) for name, bad in cases.items()}


@pytest.mark.parametrize("case", list(_bad_cases()))
def test_deframer_rejects(case):
    beats, commands, kind = _bad_cases()[case]
    run = deframe(beats, n_outputs=len(commands), seed=hash(case) % 100)
    assert run.outputs == [as_output(c) for c in commands], case
    assert run.finish == (1, kind)


def test_deframer_bad_header_drops_to_tlast():
    """In one packet (tlast only at its end) a bad header loses the rest
    of the packet; the next packet is decoded."""
    first, second = random_commands(6, 8), random_commands(3, 9)
    beats = to_beats(first, tlast="stream")
    beats[len(to_words(first[:2]))] = (0xDEADBEEF, 0)
    run = deframe(beats + to_beats(second), n_outputs=2 + len(second))
    assert run.outputs == [as_output(c) for c in first[:2] + second]
    assert run.finish == (1, DeframeError.MAGIC)


# -- the serializer at its boundary ------------------------------------------

SHAPES = [unsigned(1), unsigned(31), unsigned(32), unsigned(33), unsigned(64), unsigned(65),
          StructLayout({"a": 6, "b": ArrayLayout(8, 8)}), unsigned(129)]


@pytest.mark.parametrize("tdata_width", TDATA_WIDTHS)
@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: f"{getattr(s, 'size', None) or s.width}b")
def test_serializer(shape, tdata_width):
    rng = random.Random(tdata_width)
    bits = getattr(shape, "size", None) or shape.width
    raws = [rng.getrandbits(bits) for _ in range(25)] + [0, (1 << bits) - 1]
    lasts = [rng.getrandbits(1) for _ in raws]
    dut = WordSerializer(shape=shape, tdata_width=tdata_width)
    n = words_of(bits, tdata_width)
    assert dut.words == n
    items = [{"data": unpack(shape, r), "last": last} for r, last in zip(raws, lasts)]
    want = [{"data": w, "last": int(last and k == n - 1)}
            for r, last in zip(raws, lasts)
            for k, w in enumerate(item_words(shape, r, tdata_width))]
    cosim(dut, items, want, name=f"serializer{bits}_{tdata_width}", n_outputs=len(want),
          extra_cycles=10)
    # and at full rate: a word on every cycle
    run = cosim(dut, items, want, name="serializer_full_rate", gap=0, stall=0,
                n_outputs=len(want))
    assert run.out_cycles == list(range(1, len(want) + 1))


def refused(factory, *args, **kwargs):
    """The exception that ``factory(*args, **kwargs)`` raises, the
    half-made component it leaves collected without its "never used"
    warning."""
    with unbuilt():
        try:
            factory(*args, **kwargs)
        except (TypeError, ValueError) as exc:
            error = exc
        else:
            raise AssertionError(f"{factory.__name__}{args}{kwargs} was not refused")
        # the traceback holds the half-made component: drop it before collecting
        error.__traceback__ = None
    return error


@pytest.mark.parametrize("bad", [16, 48, 256, True, "32", None])
def test_tdata_width_checked(bad):
    message = f"tdata_width must be one of 32, 64, 128, not {bad!r}"
    for error in (refused(WordSerializer, shape=8, tdata_width=bad),
                  refused(AxiStreamShader, width=8, height=8, tdata_width=bad)):
        assert isinstance(error, ValueError) and str(error) == message


def test_top_parameters_checked():
    error = refused(AxiStreamShader, width=8.0, height=8)
    assert isinstance(error, TypeError) and str(error) == "width must be an integer, not 8.0"
    assert isinstance(refused(AxiStreamShader, 8, 8), TypeError)     # keyword-only


# -- the AXI4-Stream top against the model -----------------------------------

def check_top(commands, beats, *, tdata_width=32, seed=0, name="axis", gap=0.3, stall=0.3,
              frame_stall=0.3, errors=0):
    dut = AxiStreamShader(width=SIZE, height=SIZE, tdata_width=tdata_width)
    model = shade(commands, ShaderConfig(width=SIZE, height=SIZE))
    run = run_axis(dut, beats, gap=gap, stall=stall, frame_stall=frame_stall, seed=seed,
                   name=name)
    for k, (want, got) in enumerate(zip(model.fragments, run.fragments)):
        if want != got:
            raise CosimMismatch(f"{name}: fragment {k}: RTL {got}, model {want}")
    assert len(run.fragments) == len(model.fragments), name
    assert run.frames == [p for frame in model.frames for p in frame], name
    # tlast: every fragment's last word; the read-out's last word only
    n_frag = dut.frag_words.words
    assert [last for _, last, _ in run.frag_words] == \
        [int(k % n_frag == n_frag - 1) for k in range(len(run.frag_words))]
    frame_lasts = [k for k, (_, last, _) in enumerate(run.frame_words) if last]
    n_pixels = SIZE * SIZE * dut.frame_words.words
    assert frame_lasts == [n_pixels * (k + 1) - 1 for k in range(len(model.frames))]
    status = run.status
    assert status["shader"]["polygons"] == model.polygons
    assert status["shader"]["fragments"] == model.written
    assert status["cmd_errors"] == errors
    return model, run


@pytest.mark.parametrize("mode,tdata_width,tlast", [("gouraud", 32, "command"),
                                                     ("phong", 64, "stream"),
                                                     ("htest", 128, "command")])
def test_top_scene(mode, tdata_width, tlast):
    commands = scene(mode)
    model, run = check_top(commands, to_beats(commands, tlast=tlast), tdata_width=tdata_width,
                           seed=len(mode), name=f"axis_{mode}_{tdata_width}")
    assert len(model.fragments) > 100 and model.frames


def test_top_corrupted_header():
    """A triangle whose header word is corrupted is dropped, and only it
    (tlast on each command): the rest is the model's frame without it, and
    status counts one error."""
    commands = scene("gouraud")
    beats = to_beats(commands)
    at = len(to_words(commands[:4]))          # the header of the third triangle
    beats[at] = (beats[at][0] ^ (1 << 17), beats[at][1])
    check_top(commands[:4] + commands[5:], beats, seed=5, name="axis_corrupted", errors=1)


def test_top_corrupted_word_is_caught():
    """The same corrupted stream, compared with the frame it was meant to
    draw, fails: the check sees a bad word."""
    commands = scene("gouraud")
    beats = to_beats(commands)
    at = len(to_words(commands[:4]))
    beats[at] = (beats[at][0] ^ (1 << 17), beats[at][1])
    with pytest.raises((CosimMismatch, AssertionError)):
        check_top(commands, beats, seed=5, name="axis_corrupted_vs_intended", errors=1)


def test_top_full_rate_commands():
    """With no gap and no stall the command port takes a word on every cycle
    while the triangles fit in the vertex stage."""
    commands = scene("flat", 4)[:-1]
    _, run = check_top(commands, to_beats(commands), gap=0, stall=0, frame_stall=0,
                       name="axis_full_rate")
    config_words = len(to_words(commands[:1]))
    tri_words = run.word_cycles[config_words + 1:]
    assert tri_words == list(range(tri_words[0], tri_words[0] + len(tri_words)))


# -- the Verilog -------------------------------------------------------------

PORTS = ["s_axis_cmd_tdata", "s_axis_cmd_tvalid", "s_axis_cmd_tready", "s_axis_cmd_tlast",
         "m_axis_frag_tdata", "m_axis_frag_tvalid", "m_axis_frag_tready", "m_axis_frag_tlast",
         "m_axis_frame_tdata", "m_axis_frame_tvalid", "m_axis_frame_tready",
         "m_axis_frame_tlast", "status", "clk", "rst"]


@pytest.mark.parametrize("tdata_width", [32, 128])
def test_top_verilog_lint(tmp_path, tdata_width):
    """Lint-clean at 32 bits (items of several words) and at 128 (one word
    an item), the ports named as AXI4-Stream names them."""
    top = AxiStreamShader(width=SIZE, height=SIZE, tdata_width=tdata_width)
    text = to_verilog(top, name="hshade_axis")
    path = tmp_path / "hshade_axis.v"
    path.write_text(text)
    header = re.search(r"^module hshade_axis\((.*?)\);", text, re.S | re.M)
    assert header, "no module hshade_axis"
    assert sorted(p.strip() for p in header.group(1).split(",")) == sorted(PORTS)
    for port in ("frag", "frame"):
        assert re.search(rf"^\s*output \[{tdata_width - 1}:0\] m_axis_{port}_tdata;", text, re.M)
    assert re.search(r"^\s*input \[31:0\] s_axis_cmd_tdata;", text, re.M)
    ok, messages = lint(path, top="hshade_axis")
    assert ok, messages


# -- a SoC-side test: cocotb and cocotbext-axi under Verilator ---------------

def _item_bytes(layout, item, tdata_width):
    return b"".join(w.to_bytes(tdata_width // 8, "little")
                    for w in item_words(layout, item, tdata_width))


def cocotb_cases(tdata_width):
    """Two modes (tlast on each command; one packet for the whole stream),
    a 32 x 32 frame in four 16 x 16 tiles (a read-out packet each, each
    needing its tlast) and a stream with a corrupted header compared with
    the frame it was meant to draw, which must fail."""
    from hshade.hdl.shader import FRAME_OUT_LAYOUT, fragment_out_layout
    frag_layout = fragment_out_layout(SIZE, SIZE)
    pixel_layout = FRAME_OUT_LAYOUT

    def case(name, commands, beats, *, errors=0, expect_mismatch=False):
        model = shade(commands, ShaderConfig(width=SIZE, height=SIZE))
        assert model.frames, name
        packets, packet = [], b""
        for word, last in beats:
            packet += word.to_bytes(4, "little")
            if last:
                packets.append(packet.hex())
                packet = b""
        assert not packet
        return {"name": name, "packets": packets, "errors": errors,
                "expect_mismatch": expect_mismatch,
                "fragments": [_item_bytes(frag_layout, f, tdata_width).hex()
                              for f in model.fragments],
                "frames": [b"".join(_item_bytes(pixel_layout, p, tdata_width)
                                    for p in frame).hex() for frame in model.frames]}

    gouraud, phong = scene("gouraud"), scene("phong")
    tiles = prepare_tiles("sphere", "htest", size=2 * SIZE, tile=SIZE)[4]
    corrupted = to_beats(gouraud)
    at = len(to_words(gouraud[:4]))
    corrupted[at] = (corrupted[at][0] ^ (1 << 17), corrupted[at][1])
    return [case("gouraud", gouraud, to_beats(gouraud)),
            case("phong_one_packet", phong, to_beats(phong, tlast="stream")),
            case("four_tiles", tiles, to_beats(tiles)),
            case("corrupted_header", gouraud, corrupted, errors=1, expect_mismatch=True)]


def test_cocotb_axis(tmp_path, monkeypatch):
    """The AXI4-Stream top's Verilog under Verilator, driven by
    cocotbext-axi's AxiStreamSource and AxiStreamSink with random gaps and
    tready pauses: two scenes' and a four-tile frame's fragments and
    read-outs (a tlast-ended packet per READ_OUT) byte for byte as the
    model's, and a corrupted word caught."""
    runner_mod = pytest.importorskip("cocotb_tools.runner")
    pytest.importorskip("cocotbext.axi")
    import json
    import os
    import pathlib
    from hshade.hdl.axis import axis_status_layout
    from hshade.sim.flow.verilog import verilator_command
    tdata_width = 32
    config = {"cases": cocotb_cases(tdata_width), "gap": 0.3, "stall": 0.3, "seed": 3,
              "cmd_errors_offset": axis_status_layout()["cmd_errors"].offset}
    (tmp_path / "case.json").write_text(json.dumps(config))
    top = "hshade_axis"
    source = tmp_path / f"{top}.v"
    source.write_text(to_verilog(AxiStreamShader(width=SIZE, height=SIZE,
                                                 tdata_width=tdata_width), name=top))
    # cocotb looks for ``verilator`` on PATH: the PyPI package's (as tests/test_cocotb.py)
    cmd, env = verilator_command()
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "verilator").symlink_to(cmd[0])
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.setenv("VERILATOR_ROOT", env["VERILATOR_ROOT"])
    monkeypatch.setenv("MAKEFLAGS", "CFG_CXXFLAGS_PCH_I=-include")
    monkeypatch.setenv("HSHADE_COCOTB_CASE", str(tmp_path / "case.json"))
    runner = runner_mod.get_runner("verilator")
    runner.build(sources=[source], hdl_toplevel=top, build_dir=tmp_path / "build",
                 build_args=["-Wno-fatal", "-Wno-lint", "-Wno-style", "-O1"])
    results = runner.test(hdl_toplevel=top, test_module="axis_bench",
                          test_dir=str(pathlib.Path(__file__).parent / "cocotb"),
                          build_dir=tmp_path / "build",
                          results_xml=str(tmp_path / "results.xml"))
    from cocotb_tools.check_results import get_results
    total, failed = get_results(results)
    assert total == 1 and failed == 0
