"""Payload layouts shared by the blocks of the shading module."""

from amaranth.hdl import Mux, unsigned
from amaranth.lib import enum
from amaranth.lib.data import ArrayLayout, StructLayout

from ..formats import NORMAL, SCREEN, SCREEN_DEPTH


__all__ = ["Mode", "VERTEX_LAYOUT", "TRIANGLE_CMD_LAYOUT", "TRIANGLE_LAYOUT", "POLY_ID_WIDTH",
           "passes_of"]

#: Polygon ids wrap at this many bits.
POLY_ID_WIDTH = 16


class Mode(enum.Enum, shape=2):
    """The shading mode of a polygon."""
    FLAT = 0
    GOURAUD = 1
    PHONG = 2
    HTEST = 3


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


def passes_of(mode):
    """Light passes a polygon of ``mode`` needs in the vertex stage."""
    return Mux(mode == Mode.FLAT, 1, Mux(mode == Mode.PHONG, 0, 3))
