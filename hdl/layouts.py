"""Payload layouts shared by the blocks of the shading module."""

from functools import lru_cache

from amaranth.hdl import Mux, unsigned
from amaranth.lib import enum
from amaranth.lib.data import ArrayLayout, StructLayout

from ..formats import FRAME_XY, MODE_PASSES, NORMAL, POLY_ID_WIDTH, SCREEN_DEPTH, screen_format


__all__ = ["Mode", "TILE_ORIGIN", "vertex_layout", "triangle_cmd_layout", "triangle_layout",
           "VERTEX_LAYOUT", "TRIANGLE_CMD_LAYOUT", "TRIANGLE_LAYOUT", "POLY_ID_WIDTH", "PASSES",
           "passes_of"]



class Mode(enum.Enum, shape=3):
    """The shading mode of a polygon (numbered as
    :data:`hshade.formats.MODE_NAMES`)."""
    FLAT = 0
    GOURAUD = 1
    PHONG = 2
    HTEST = 3
    ADAPTIVE = 4


#: The frame pixel at a tile's top-left corner, as a CLEAR command carries
#: it (docs/shader.md, "Tiles").
TILE_ORIGIN = StructLayout({"x": FRAME_XY.shape, "y": FRAME_XY.shape})

@lru_cache(maxsize=None)
def vertex_layout(subpixel_bits=0):
    """One vertex of a command: screen position (``subpixel_bits``
    fractional bits), depth, vertex normal."""
    screen = screen_format(subpixel_bits)
    return StructLayout({
        "x": screen.shape,
        "y": screen.shape,
        "z": SCREEN_DEPTH.shape,
        "normal": ArrayLayout(NORMAL.shape, 3),
    })


@lru_cache(maxsize=None)
def triangle_cmd_layout(subpixel_bits=0):
    """A triangle command: three vertices, the face normal (flat mode; the
    centroid normal in adaptive mode), the mode."""
    return StructLayout({
        "v": ArrayLayout(vertex_layout(subpixel_bits), 3),
        "face": ArrayLayout(NORMAL.shape, 3),
        "mode": Mode,
    })


@lru_cache(maxsize=None)
def triangle_layout(subpixel_bits=0):
    """A triangle inside the module: the command and the polygon id it was
    given."""
    fields = {name: field.shape for name, field in triangle_cmd_layout(subpixel_bits)}
    return StructLayout({**fields, "poly": unsigned(POLY_ID_WIDTH)})


#: The layouts of a module with whole-pixel positions (the default).
VERTEX_LAYOUT = vertex_layout(0)
TRIANGLE_CMD_LAYOUT = triangle_cmd_layout(0)
TRIANGLE_LAYOUT = triangle_layout(0)


#: Light passes a polygon of each mode needs in the vertex stage
#: (:data:`hshade.formats.MODE_PASSES`).
PASSES = {mode: MODE_PASSES[mode.value] for mode in Mode}


def passes_of(mode):
    """:data:`PASSES` of ``mode``, a value of the :class:`Mode` shape."""
    return Mux(mode == Mode.FLAT, PASSES[Mode.FLAT],
               Mux(mode == Mode.PHONG, PASSES[Mode.PHONG],
                   Mux(mode == Mode.ADAPTIVE, PASSES[Mode.ADAPTIVE], PASSES[Mode.GOURAUD])))
