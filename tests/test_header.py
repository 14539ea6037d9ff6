"""The C header generated from the layouts (sim/host/header.py): it compiles
clean; a C program that packs one command of each kind writes the very
bytes that the Python host's to_words packs; its field readers decode a
fragment and a frame pixel as the Python unpacker does; and the word map
of docs/axis.md is what the layouts give now."""

import pathlib
import re
import shutil
import struct
import subprocess

import pytest
from amaranth.lib import data

from hshade.formats import MODE_NAMES
from hshade.hdl.axis import BODY_LAYOUT, CommandHeader, body_layouts, body_words
from hshade.hdl.shader import FRAME_OUT_LAYOUT, Op, fragment_out_layout
from hshade.model.shader import OP_CLEAR, OP_CONFIG, OP_READ_OUT, triangle_command
from hshade.sim.host.header import DOC, c_header, doc_block_pattern, doc_tables, leaves
from hshade.sim.render import prepare
from hshade.sim.host.words import item_words, to_words


ROOT = pathlib.Path(__file__).resolve().parent.parent
CC = shutil.which("cc")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (`cc`) on PATH")
FLAGS = ["-Wall", "-Wextra", "-pedantic", "-Werror", "-std=c99"]


def commands_of_each_kind():
    """A CONFIG (square10's light), a TRIANGLE with negative and extreme
    values, a CLEAR and a READ_OUT."""
    _, setup, _ = prepare("square10", "phong", 16)
    config = {"op": OP_CONFIG, "body": {"config": setup.port_value()}}
    tri = triangle_command([(-2048, 2047), (5, -7), (1000, -1000)], [0, 65535, 12345],
                           [(-32768, 0, 32767), (1, -1, 2), (-300, 400, -500)], (7, -8, 9), 3)
    clear = {"op": OP_CLEAR, "body": {"clear": {"x": 2047, "y": 640}}}
    return [config, tri, clear, {"op": OP_READ_OUT, "body": {"read_out": {"clear": 1}}}]


def _args(op, command, bits=0):
    """The C arguments of ``hshade_pack_<op>`` for ``command`` (positions
    with ``bits`` subpixel bits): its leaves' values, in the header's
    order."""
    member = {Op.CONFIG: "config", Op.TRIANGLE: "triangle", Op.CLEAR: "clear",
              Op.READ_OUT: "read_out"}.get(op)
    values = []
    for leaf in leaves(body_layouts(bits)[op]) if member else []:
        value = command["body"][member]
        for part in leaf.parts:
            value = value[part]
        values.append(str(int(value)))
    return values


def _compile_and_run(tmp_path, main, bits=0):
    (tmp_path / "hshade.h").write_text(c_header(subpixel_bits=bits))
    (tmp_path / "main.c").write_text('#include <stdio.h>\n#include "hshade.h"\n' + main)
    exe = tmp_path / "main"
    subprocess.run([CC, *FLAGS, "-o", str(exe), str(tmp_path / "main.c")], check=True,
                   capture_output=True, text=True)
    return subprocess.run([str(exe)], check=True, capture_output=True).stdout


@needs_cc
@pytest.mark.parametrize("size", [16, 64])
def test_header_compiles(tmp_path, size):
    path = tmp_path / "shader.h"
    path.write_text(c_header(width=size, height=size))
    proc = subprocess.run([CC, "-x", "c", "-fsyntax-only", *FLAGS, str(path)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


@needs_cc
@pytest.mark.parametrize("bits", [0, 4])
def test_c_packing_is_to_words_byte_for_byte(tmp_path, bits):
    """The header's packers write :func:`to_words`' words, for the default
    module and for one with 4 subpixel bits (a triangle a word longer)."""
    commands = commands_of_each_kind()
    body = ["int main(void)", "{", "    uint32_t words[HSHADE_MAX_WORDS];", "    unsigned n;"]
    for command in commands:
        op = Op(command["op"])
        args = ", ".join(["words"] + _args(op, command, bits))
        body += [f"    n = hshade_pack_{op.name.lower()}({args});",
                 "    fwrite(words, sizeof words[0], n, stdout);"]
    body += ["    return 0;", "}", ""]
    out = _compile_and_run(tmp_path, "\n".join(body), bits)
    words = to_words(commands, subpixel_bits=bits)
    assert out == struct.pack(f"<{len(words)}I", *words)
    assert len(out) == 4 * sum(body_words(bits)[Op(c["op"])] + 1 for c in commands)


@needs_cc
def test_c_reads_items_as_python_unpacks(tmp_path):
    """``hshade_get_bits`` (and the sign extension of a signed field) on a
    fragment's and a frame pixel's words gives their fields."""
    layouts = {"FRAG": fragment_out_layout(64, 64),
               "FRAME": FRAME_OUT_LAYOUT}
    items = {"FRAG": {"x": 2047, "y": 1, "z": 0xBEEF, "rgb": [255, 0, 129], "passed": 1,
                      "phong": 0, "poly": 0xFFFE},
             "FRAME": {"x": 5, "y": 1062, "z": 65535, "rgb": [1, 2, 3]}}
    body = ["int main(void)", "{"]
    want = []
    for name, layout in layouts.items():
        words = item_words(layout, items[name])
        body.append(f"    {{ static const uint32_t w[] = {{{', '.join(f'{x}u' for x in words)}}};")
        for leaf in leaves(layout):
            p = f"HSHADE_{name}_{leaf.c_name}"
            body.append(f'        printf("%ld\\n", (long)(({p}_SIGNED) ? hshade_sign_extend('
                        f'hshade_get_bits(w, {p}_OFFSET, {p}_WIDTH), {p}_WIDTH) : (int32_t)'
                        f'hshade_get_bits(w, {p}_OFFSET, {p}_WIDTH)));')
            value = items[name]
            for part in leaf.parts:
                value = value[part]
            want.append(value)
        body.append("    }")
    body += ["    return 0;", "}", ""]
    out = _compile_and_run(tmp_path, "\n".join(body)).decode().split()
    assert list(map(int, out)) == want


def test_header_defines_are_the_layouts():
    """A few of the header's numbers against the layouts themselves."""
    text = c_header()
    defines = dict(re.findall(r"#define (\w+)\s+(\w+)u\b", text))
    tri = BODY_LAYOUT[Op.TRIANGLE]
    v1 = tri["v"].shape.elem_shape
    assert int(defines["HSHADE_TRIANGLE_V1_Z_OFFSET"]) == \
        tri["v"].offset + v1.size + v1["z"].offset
    assert int(defines["HSHADE_TRIANGLE_MODE_WIDTH"]) == (len(MODE_NAMES) - 1).bit_length() == 3
    assert int(defines["HSHADE_HEADER_LENGTH_OFFSET"]) == \
        data.Layout.cast(CommandHeader)["length"].offset
    assert int(defines["HSHADE_TRIANGLE_WORDS"]) == 1 + -(-tri.size // 32)
    assert int(defines["HSHADE_OP_READ_OUT"]) == Op.READ_OUT.value


def test_doc_word_map_is_current():
    """Every generated block of docs/axis.md is what the layouts give now
    (refresh them with ``python -m hshade.sim.host.header --docs``)."""
    text = (ROOT / DOC).read_text()
    tables = doc_tables()
    blocks = doc_block_pattern().findall(text)
    assert {name for _, name, _, _ in blocks} == set(tables), f"{DOC}: blocks missing"
    for _, name, quoted, _ in blocks:
        assert quoted == tables[name], (f"{DOC}: the {name} table has changed; run "
                                        f"python -m hshade.sim.host.header --docs")
