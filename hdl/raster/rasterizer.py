"""The rasterizer: the set-up (:class:`.setup.TriangleSetup`) feeding the
span walker (:class:`.walker.SpanWalker`) in one module."""

from amaranth.hdl import Module
from amaranth.lib import wiring, stream
from amaranth.lib.wiring import In, Out

from ...formats import RasterConfig, RASTER_LANES
from ..layouts import TILE_ORIGIN
from .records import fragment_layout, screen_triangle_layout
from .setup import SETUP_LATENCY, TriangleSetup
from .walker import WALKER_LATENCY, SpanWalker


__all__ = ["Rasterizer"]


class Rasterizer(wiring.Component):
    """Triangle set-up and scanline DDA walker: triangles in, the fragments
    the top-left rule gives them out, in order (triangle by triangle, rows
    top down, pixels left to right), one per cycle at most.

    Parameters (keyword-only; see :class:`hshade.formats.RasterConfig`)
    ----------
    width, height : the viewport (the tile), 1..2048 (default 64 x 64)
    tag_width : bits of the tag copied from a triangle to its fragments
    attr_frac : fractional bits of the interpolators (16)
    table_size, log_frac, mant_frac : the set-up dividers' precision
    subpixel_bits : fractional bits of the vertex positions, 0..8 (0)

    Members
    -------
    i : In(stream.Signature(screen_triangle_layout(cfg)))
        ``v[3]`` of ``x``, ``y`` (``cfg.screen``: -2048..2047 pixels, with
        ``subpixel_bits`` fractional bits), ``z`` (SCREEN_DEPTH),
        ``attr[3]`` (ATTR); ``tag``.
    o : Out(stream.Signature(fragment_layout(cfg)))
        ``x`` (0..width-1), ``y`` (0..height-1), ``z``, ``attr[3]``, ``tag``,
        in the tile's coordinates.
    origin : In(TILE_ORIGIN)
        The frame pixel at the viewport's top-left corner (0, 0 by
        default), taken with each triangle (:class:`TriangleSetup`).
    busy : Out(1)
        A triangle is in the set-up or being walked, or a fragment is on its
        way out.
    """
    def __init__(self, **params):
        self.cfg = cfg = RasterConfig(**params)
        super().__init__({
            "i": In(stream.Signature(screen_triangle_layout(cfg))),
            "o": Out(stream.Signature(fragment_layout(cfg))),
            "origin": In(TILE_ORIGIN),
            "busy": Out(1),
        })

    #: Cycles from a triangle taken to its record ready for the walker.
    setup_latency = SETUP_LATENCY

    #: Cycles from a triangle taken by an idle rasterizer to its first
    #: fragment valid, when its first row has a pixel.
    latency = SETUP_LATENCY + WALKER_LATENCY

    #: Triangles are taken every ``RASTER_LANES`` cycles at most.
    initiation_interval = RASTER_LANES

    def elaborate(self, platform):
        m = Module()
        m.submodules.setup = setup = TriangleSetup(self.cfg, ready_ahead=True)
        m.submodules.walker = walker = SpanWalker(self.cfg)
        wiring.connect(m, wiring.flipped(self.i), setup.i)
        wiring.connect(m, setup.o, walker.i)
        wiring.connect(m, walker.o, wiring.flipped(self.o))
        m.d.comb += [setup.o_ready_next.eq(walker.i_ready_next), setup.origin.eq(self.origin),
                     self.busy.eq(setup.busy | walker.busy)]
        return m
