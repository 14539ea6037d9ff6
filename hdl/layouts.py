"""Payload layouts shared by the blocks of the shading module."""

from amaranth.hdl import Mux, unsigned
from amaranth.lib import enum
from amaranth.lib.data import ArrayLayout, StructLayout

from ..formats import FRAME_XY, MODE_PASSES, NORMAL, POLY_ID_WIDTH, SCREEN, SCREEN_DEPTH


__all__ = ["Mode", "TILE_ORIGIN", "VERTEX_LAYOUT", "TRIANGLE_CMD_LAYOUT", "TRIANGLE_LAYOUT", "POLY_ID_WIDTH",
           "PASSES", "passes_of"]



class Mode(enum.Enum, shape=2):
    """The shading mode of a polygon (numbered as
    :data:`hshade.formats.MODE_NAMES`)."""
    FLAT = 0
    GOURAUD = 1
    PHONG = 2
    HTEST = 3


#: The frame pixel at a tile's top-left corner, as a CLEAR command carries
#: it (docs/shader.md, "Tiles").
TILE_ORIGIN = StructLayout({"x": FRAME_XY.shape, "y": FRAME_XY.shape})

#: One vertex of a command: screen position, depth, vertex normal.
VERTEX_LAYOUT = StructLayout({
    "x": SCREEN.shape,
    "y": SCREEN.shape,
    "z": SCREEN_DEPTH.shape,
    "normal": ArrayLayout(NORMAL.shape, 3),
})

#: A triangle command: three vertices, the face normal (flat mode), the mode.
TRIANGLE_CMD_LAYOUT = StructLayout({
    "v": ArrayLayout(VERTEX_LAYOUT, 3),
    "face": ArrayLayout(NORMAL.shape, 3),
    "mode": Mode,
})

#: A triangle inside the module: the command and the polygon id it was given.
TRIANGLE_LAYOUT = StructLayout({
    "v": ArrayLayout(VERTEX_LAYOUT, 3),
    "face": ArrayLayout(NORMAL.shape, 3),
    "mode": Mode,
    "poly": unsigned(POLY_ID_WIDTH),
})


#: Light passes a polygon of each mode needs in the vertex stage
#: (:data:`hshade.formats.MODE_PASSES`).
PASSES = {mode: MODE_PASSES[mode.value] for mode in Mode}


def passes_of(mode):
    """:data:`PASSES` of ``mode``, a value of the :class:`Mode` shape."""
    return Mux(mode == Mode.FLAT, PASSES[Mode.FLAT],
               Mux(mode == Mode.PHONG, PASSES[Mode.PHONG], PASSES[Mode.GOURAUD]))
