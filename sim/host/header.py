"""The word interface's definition for other languages, from the layouts.

:func:`c_header` writes a C99 header: the op codes, the header word's
fields, each command's length in words, the offset and width of every body
field (``HSHADE_TRIANGLE_V0_X_OFFSET``: bit offset in the body, whose bit 0
is bit 0 of the command's word 1) and of every fragment and frame pixel
field, and ``static inline`` helpers that pack each command into its words
(``hshade_pack_triangle(words, v0_x, ...)``) and read a field of an item.
:func:`doc_tables` writes the word map of ``docs/axis.md`` (its generated
blocks are checked to be current by the tests; ``python -m
hshade.sim.host.header --docs`` rewrites them, ``python -m hshade.sim.host.header
FILE.h`` writes the header).

Everything here walks :class:`~hshade.hdl.axis.CommandHeader`,
``COMMAND_LAYOUT.body``'s members and the output layouts; no offset is
written by hand.
"""

import pathlib
import re
import sys

from amaranth.hdl import Shape

from ...formats import ShaderConfig
from ...hdl.axis import (BODY_LAYOUT, BODY_WORDS, HEADER_MAGIC, TDATA_WIDTHS, WORD_BITS,
                        body_layouts, body_words,
                        CommandHeader, DeframeError, axis_status_layout, words_of)
from ...hdl.pipeline import layout_leaves
from ...hdl.shader import FRAME_OUT_LAYOUT, Op, fragment_out_layout


__all__ = ["Leaf", "leaves", "c_header", "doc_tables", "DOC", "doc_block_pattern",
           "update_doc"]


class Leaf:
    """A scalar field of a layout: its path's parts (``["v", 0, "x"]``), bit
    offset, width and signedness."""
    def __init__(self, parts, offset, shape):
        shape = Shape.cast(shape)
        self.parts, self.offset, self.width, self.signed = parts, offset, shape.width, shape.signed

    @property
    def c_name(self):
        """``V0_X``, ``NORMAL1``: names joined by ``_``, an index glued to
        the name before it."""
        out = []
        for part in self.parts:
            if isinstance(part, int):
                out[-1] += str(part)
            else:
                out.append(part.upper())
        return "_".join(out)

    @property
    def path(self):
        """``v[0].x``, as the payload dicts name it."""
        text = ""
        for part in self.parts:
            text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else part)
        return text


def leaves(layout):
    """Every scalar field of ``layout``, in offset order
    (:func:`~hshade.hdl.pipeline.layout_leaves`)."""
    return sorted((Leaf(list(path), offset, shape) for offset, shape, path
                   in layout_leaves(layout)), key=lambda leaf: leaf.offset)


#: Items whose fields the header describes, for a viewport.
def _items(width, height):
    return {"FRAG": fragment_out_layout(width, height),
            "FRAME": FRAME_OUT_LAYOUT}


def _c_type(leaf):
    if leaf.width > 32:
        raise ValueError(f"field {leaf.path} has {leaf.width} bits: more than a uint32_t")
    return "int32_t" if leaf.signed else "uint32_t"


_C_HELPERS = """\
/* OR the low `width` bits of `value` into `words` at bit `offset` (words
 * little-endian: bit k is bit k % 32 of words[k / 32]). The bits above
 * `width` are dropped: pass a value in the field's range. */
static inline void hshade_put_bits(uint32_t *words, unsigned offset, unsigned width,
                                   uint32_t value)
{
    unsigned shift = offset % 32u;
    uint32_t mask = width >= 32u ? 0xFFFFFFFFu : ((uint32_t)1 << width) - 1u;
    value &= mask;
    words[offset / 32u] |= value << shift;
    if (shift + width > 32u)
        words[offset / 32u + 1u] |= value >> (32u - shift);
}

/* The `width`-bit field at bit `offset` of `words`, zero-extended. */
static inline uint32_t hshade_get_bits(const uint32_t *words, unsigned offset, unsigned width)
{
    unsigned shift = offset % 32u;
    uint32_t mask = width >= 32u ? 0xFFFFFFFFu : ((uint32_t)1 << width) - 1u;
    uint32_t value = words[offset / 32u] >> shift;
    if (shift + width > 32u)
        value |= words[offset / 32u + 1u] << (32u - shift);
    return value & mask;
}

/* A `width`-bit two's complement field read by hshade_get_bits, sign-extended. */
static inline int32_t hshade_sign_extend(uint32_t value, unsigned width)
{
    uint32_t sign = (uint32_t)1 << (width - 1u);
    return (int32_t)((value ^ sign) - sign);
}

/* The header word of a command. */
static inline uint32_t hshade_header(unsigned op, unsigned length)
{
    uint32_t word = 0;
    hshade_put_bits(&word, HSHADE_HEADER_OP_OFFSET, HSHADE_HEADER_OP_WIDTH, op);
    hshade_put_bits(&word, HSHADE_HEADER_LENGTH_OFFSET, HSHADE_HEADER_LENGTH_WIDTH, length);
    hshade_put_bits(&word, HSHADE_HEADER_MAGIC_OFFSET, HSHADE_HEADER_MAGIC_WIDTH,
                    HSHADE_HEADER_MAGIC);
    return word;
}
"""


def _define(lines, name, value):
    lines.append(f"#define {name:<40} {value}")


def c_header(cfg=None, *, guard="HSHADE_H", **params):
    """The text of the C header of the module of ``cfg`` (a
    :class:`~hshade.formats.ShaderConfig`, or its parameters as keywords):
    the fragment and frame fields of its ``width`` x ``height`` buffers and
    the command words of its ``subpixel_bits``."""
    cfg = ShaderConfig.make(cfg, **params)
    width, height, subpixel_bits = cfg.width, cfg.height, cfg.subpixel_bits
    body_layout, body_length = body_layouts(subpixel_bits), body_words(subpixel_bits)
    lines = [f"/* hshade: the command words of the shading module's AXI4-Stream port, and",
             f" * its fragment and frame items ({width} x {height} module, {subpixel_bits}",
             f" * subpixel bits). Generated by hshade.sim.host.header from the RTL's layouts;",
             f" * do not edit. */",
             f"#ifndef {guard}", f"#define {guard}", "", "#include <stdint.h>", ""]
    _define(lines, "HSHADE_WORD_BITS", f"{WORD_BITS}u")
    _define(lines, "HSHADE_SUBPIXEL_BITS", f"{subpixel_bits}u")
    _define(lines, "HSHADE_HEADER_MAGIC", f"0x{HEADER_MAGIC:04X}u")
    for leaf in leaves(CommandHeader):
        _define(lines, f"HSHADE_HEADER_{leaf.c_name}_OFFSET", f"{leaf.offset}u")
        _define(lines, f"HSHADE_HEADER_{leaf.c_name}_WIDTH", f"{leaf.width}u")
    lines.append("")
    for op in Op:
        _define(lines, f"HSHADE_OP_{op.name}", f"{op.value}u")
    for op in Op:
        _define(lines, f"HSHADE_{op.name}_BODY_WORDS", f"{body_length[op]}u")
        _define(lines, f"HSHADE_{op.name}_WORDS", f"{body_length[op] + 1}u")
    _define(lines, "HSHADE_MAX_WORDS", f"{max(body_length.values()) + 1}u")
    lines.append("")
    lines.append("/* Command-port errors, status.cmd_error. */")
    for kind in DeframeError:
        _define(lines, f"HSHADE_ERROR_{kind.name}", f"{kind.value}u")
    for op in Op:
        if body_layout[op] is None:
            continue
        lines += ["", f"/* {op.name} body fields: bit offset in the body (word 1 bit 0 is "
                  f"bit 0), width. */"]
        for leaf in leaves(body_layout[op]):
            _define(lines, f"HSHADE_{op.name}_{leaf.c_name}_OFFSET", f"{leaf.offset}u")
            _define(lines, f"HSHADE_{op.name}_{leaf.c_name}_WIDTH", f"{leaf.width}u")
    for item, layout in _items(width, height).items():
        lines += ["", f"/* {item} item fields (bit offset in the item, width, signed); words "
                  f"per item at each tdata width. */"]
        _define(lines, f"HSHADE_{item}_BITS", f"{layout.size}u")
        for tw in TDATA_WIDTHS:
            _define(lines, f"HSHADE_{item}_WORDS_{tw}", f"{words_of(layout.size, tw)}u")
        for leaf in leaves(layout):
            for what, value in (("OFFSET", leaf.offset), ("WIDTH", leaf.width),
                                ("SIGNED", int(leaf.signed))):
                _define(lines, f"HSHADE_{item}_{leaf.c_name}_{what}", f"{value}u")
    lines += ["", "/* status sideband bits (AxiStreamShader.status). */"]
    for leaf in leaves(axis_status_layout()):
        _define(lines, f"HSHADE_STATUS_{leaf.c_name}_OFFSET", f"{leaf.offset}u")
        _define(lines, f"HSHADE_STATUS_{leaf.c_name}_WIDTH", f"{leaf.width}u")
    lines += ["", _C_HELPERS]
    for op in Op:
        lines += _pack_function(op, body_layout[op], body_length[op])
    lines += [f"#endif /* {guard} */", ""]
    return "\n".join(lines)


def _pack_function(op, layout, length):
    """A ``static inline`` packer of one command (its body ``layout`` and
    ``length`` in words): writes its words (zeroes first), returns how
    many."""
    name = op.name.lower()
    fields = leaves(layout) if layout is not None else []
    args = ["uint32_t *words"] + [f"{_c_type(f)} {f.c_name.lower()}" for f in fields]
    out = [f"/* The {length + 1} words of a {op.name} command into `words`; "
           f"returns the count. */",
           *_wrap(f"static inline unsigned hshade_pack_{name}(", args), "{",
           "    unsigned k;",
           f"    for (k = 0; k < HSHADE_{op.name}_WORDS; k++)", "        words[k] = 0;",
           f"    words[0] = hshade_header(HSHADE_OP_{op.name}, HSHADE_{op.name}_BODY_WORDS);"]
    for f in fields:
        prefix = f"HSHADE_{op.name}_{f.c_name}"
        out.append(f"    hshade_put_bits(words + 1, {prefix}_OFFSET, {prefix}_WIDTH, "
                   f"(uint32_t){f.c_name.lower()});")
    out += [f"    return HSHADE_{op.name}_WORDS;", "}", ""]
    return out


def _wrap(opening, args, limit=96):
    """A C declaration's lines: ``opening``, then ``args`` as many to a
    line as fit, aligned under the first."""
    lines, line = [], opening
    for k, arg in enumerate(args):
        piece = arg + (", " if k < len(args) - 1 else ")")
        if len(line) + len(piece.rstrip()) > limit and line.strip() and line != opening:
            lines.append(line.rstrip())
            line = " " * len(opening)
        line += piece
    return lines + [line]


def _bits_in_words(offset, width, first_word=0):
    """``w3[28..31] w4[0..7]``: where a field lies in the words."""
    spans, bit, end = [], offset, offset + width
    while bit < end:
        word, lo = divmod(bit, WORD_BITS)
        hi = min(WORD_BITS - 1, lo + end - bit - 1)
        spans.append(f"w{word + first_word}[{lo}..{hi}]" if hi > lo else
                     f"w{word + first_word}[{lo}]")
        bit += hi - lo + 1
    return " ".join(spans)


def _field_table(layout, first_word, heading):
    rows = [f"| {heading} | bits | width | signed | words |", "|---|---|---|---|---|"]
    for leaf in leaves(layout):
        rows.append(f"| `{leaf.path}` | {leaf.offset}..{leaf.offset + leaf.width - 1} | "
                    f"{leaf.width} | {'yes' if leaf.signed else 'no'} | "
                    f"{_bits_in_words(leaf.offset, leaf.width, first_word)} |")
    return "\n".join(rows) + "\n"


def doc_tables(cfg=None, **params):
    """The generated blocks of ``docs/axis.md`` for the module of ``cfg``
    (or its parameters; the default module), by name: markdown text."""
    cfg = ShaderConfig.make(cfg, **params)
    width, height = cfg.width, cfg.height
    tables = {}
    header = [f"| field | bits | width | value |", "|---|---|---|---|"]
    values = {"op": "the op (below)", "reserved": "0",
              "length": "body words: the op's (below)", "magic": f"`0x{HEADER_MAGIC:04X}`"}
    for leaf in leaves(CommandHeader):
        header.append(f"| `{leaf.path}` | {leaf.offset}..{leaf.offset + leaf.width - 1} | "
                      f"{leaf.width} | {values[leaf.path]} |")
    tables["header"] = "\n".join(header) + "\n"
    ops = ["| op | code | body | body bits | body words | words |", "|---|---|---|---|---|---|"]
    for op in Op:
        layout = BODY_LAYOUT[op]
        ops.append(f"| {op.name} | {op.value} | {'-' if layout is None else op.name.lower()} | "
                   f"{0 if layout is None else layout.size} | {BODY_WORDS[op]} | "
                   f"{BODY_WORDS[op] + 1} |")
    tables["ops"] = "\n".join(ops) + "\n"
    for op in Op:
        if BODY_LAYOUT[op] is not None:
            tables[op.name.lower()] = _field_table(BODY_LAYOUT[op], 1, "field")
    for item, layout in _items(width, height).items():
        counts = ", ".join(f"{words_of(layout.size, tw)} at {tw}" for tw in TDATA_WIDTHS)
        tables[item.lower()] = (f"{layout.size} bits; words per item: {counts} bits of "
                                f"tdata. The words column is for 32-bit tdata.\n\n"
                                + _field_table(layout, 0, "field"))
    tables["status"] = _field_table(axis_status_layout(), 0, "field")
    return tables


#: The document holding the generated blocks, from the repository's root.
DOC = "docs/axis.md"


def doc_block_pattern():
    """A generated block: ``<!-- word-map: NAME -->`` ... ``<!-- /word-map -->``."""
    return re.compile(r"(<!-- word-map: (\w+) -->\n)(.*?)(<!-- /word-map -->)", re.S)


def update_doc(path, **params):
    """Rewrite the generated blocks of ``path``; return whether it changed."""
    path = pathlib.Path(path)
    text = path.read_text()
    tables = doc_tables(**params)
    new = doc_block_pattern().sub(lambda m: m.group(1) + tables[m.group(2)] + m.group(4), text)
    if new != text:
        path.write_text(new)
    return new != text


if __name__ == "__main__":
    if sys.argv[1:] == ["--docs"]:
        root = pathlib.Path(__file__).resolve().parents[2]
        print(DOC if update_doc(root / DOC) else "no block changed")
    elif len(sys.argv) == 2 and not sys.argv[1].startswith("-"):
        pathlib.Path(sys.argv[1]).write_text(c_header())
        print(f"wrote {sys.argv[1]}")
    else:
        sys.exit("usage: python -m hshade.sim.host.header (--docs | FILE.h)")
