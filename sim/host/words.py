"""The host's side of the word interface (:mod:`hshade.hdl.axis`).

:func:`to_words` packs commands (the dicts that the ``cmd`` stream, the
model and both engines take) into 32-bit words through the same layouts as
the RTL: :class:`~hshade.hdl.axis.CommandHeader` and the members of
``COMMAND_LAYOUT.body``, by :func:`~hshade.sim.engines.harness.pack`, which places
each field at its layout offset. :func:`from_words` is its inverse, so that
a word stream goes to the model as ``shade(from_words(words))``.
:func:`item_words` and :func:`items_of_words` do the same for a wide item
(a fragment, a frame pixel) in ``tdata_width``-bit words.
"""

import numbers

from amaranth.hdl import Shape
from amaranth.lib import data

from ...hdl.axis import (BODY_MEMBER, HEADER_MAGIC, WORD_BITS, body_layouts, body_words,
                        CommandHeader, words_of)
from ...hdl.shader import Op
from .payloads import pack, unpack


__all__ = ["TLAST_MODES", "header_word", "command_words", "to_words", "to_beats", "commands_of",
           "from_words", "item_words", "items_of_words"]

_HEADER = data.Layout.cast(CommandHeader)
_MASK = (1 << WORD_BITS) - 1

#: The body of a command given without one, as the ``cmd`` port's zero
#: body: a CLEAR of the tile at (0, 0), the frame's own; a READ_OUT that
#: keeps the buffers.
_NO_BODY = {Op.CLEAR: {"x": 0, "y": 0}, Op.READ_OUT: {"clear": 0}}

#: Where :func:`to_beats` puts ``tlast``: on each command's last word, or
#: only on the stream's last word (a DMA engine's one packet).
TLAST_MODES = ("command", "stream")


def header_word(op, length=None, *, magic=HEADER_MAGIC, reserved=0, subpixel_bits=0):
    """The header word of a command of ``op`` (its own body length, for a
    module with ``subpixel_bits``, unless ``length`` is given: a test's bad
    header)."""
    op = Op(op)
    length = body_words(subpixel_bits)[op] if length is None else length
    return pack(_HEADER, {"op": op.value, "reserved": reserved, "length": length,
                          "magic": magic})


def command_words(command, *, subpixel_bits=0):
    """The words of one command: its header and its body's words (positions
    with ``subpixel_bits``)."""
    op = Op(command["op"])
    words = [header_word(op, subpixel_bits=subpixel_bits)]
    member = BODY_MEMBER[op]
    if member is not None:
        raw = pack(body_layouts(subpixel_bits)[op], command["body"].get(member, _NO_BODY.get(op)),
                   path=f"body.{member}")
        words += [(raw >> (WORD_BITS * k)) & _MASK for k in range(body_words(subpixel_bits)[op])]
    return words


def to_words(commands, *, subpixel_bits=0):
    """The word stream of ``commands``, one after the other."""
    return [w for command in commands
            for w in command_words(command, subpixel_bits=subpixel_bits)]


def to_beats(commands, *, tlast="command", subpixel_bits=0):
    """``(word, last)`` of each word of ``commands``: ``tlast`` on the last
    word of each command (``"command"``) or of the stream (``"stream"``)."""
    if tlast not in TLAST_MODES:
        raise ValueError(f"tlast must be one of {', '.join(TLAST_MODES)}, not {tlast!r}")
    beats = []
    for command in commands:
        words = command_words(command, subpixel_bits=subpixel_bits)
        beats += [(w, int(tlast == "command" and k == len(words) - 1))
                  for k, w in enumerate(words)]
    if beats and tlast == "stream":
        beats[-1] = (beats[-1][0], 1)
    return beats


def from_words(words, *, subpixel_bits=0):
    """The commands of a well-formed word stream (inverse of
    :func:`to_words`); raises ``ValueError`` at a bad header or a stream
    that ends inside a command, naming the word."""
    layouts, lengths = body_layouts(subpixel_bits), body_words(subpixel_bits)
    commands, k = [], 0
    while k < len(words):
        head = unpack(_HEADER, words[k])
        if head["magic"] != HEADER_MAGIC or head["reserved"] != 0:
            raise ValueError(f"word {k} ({words[k]:#010x}) is not a command header")
        op = Op(head["op"])
        if head["length"] != lengths[op]:
            raise ValueError(f"word {k}: a {op.name} has {lengths[op]} body words, "
                             f"not {head['length']}")
        body = words[k + 1:k + 1 + lengths[op]]
        if len(body) != lengths[op]:
            raise ValueError(f"word {k}: the stream ends inside a {op.name}")
        member = BODY_MEMBER[op]
        raw = sum(w << (WORD_BITS * j) for j, w in enumerate(body))
        commands.append({"op": op.value, "body": {} if member is None else
                         {member: unpack(layouts[op], raw & ((1 << layouts[op].size) - 1))}})
        k += 1 + lengths[op]
    return commands


def commands_of(stream, *, subpixel_bits=0):
    """``stream`` as command payloads: a list of them as it is, or a word
    stream (integers, as :func:`to_words` makes it) decoded by
    :func:`from_words`. Both engines of the whole module take either (the
    model, which does not depend on the RTL's layouts, takes
    ``from_words(words)``)."""
    stream = list(stream)
    if stream and all(isinstance(w, numbers.Integral) for w in stream):
        return from_words([int(w) for w in stream], subpixel_bits=subpixel_bits)
    return stream


def item_words(shape, item, tdata_width=32):
    """The words of one item (a dict, or raw bits if an int) of layout
    ``shape``, least significant first, as a
    :class:`~hshade.hdl.axis.WordSerializer` sends them."""
    raw = item if isinstance(item, int) else pack(shape, item)
    return [(raw >> (tdata_width * k)) & ((1 << tdata_width) - 1)
            for k in range(words_of(_bits(shape), tdata_width))]


def items_of_words(shape, words, tdata_width=32):
    """The items (dicts) of a word stream of layout ``shape`` items."""
    n = words_of(_bits(shape), tdata_width)
    if len(words) % n:
        raise ValueError(f"{len(words)} words are not whole items of {n} words")
    return [unpack(shape, sum(w << (tdata_width * j) for j, w in enumerate(words[k:k + n])))
            for k in range(0, len(words), n)]


def _bits(shape):
    return shape.size if isinstance(shape, data.Layout) else Shape.cast(shape).width
