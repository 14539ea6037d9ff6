"""Triangle set-up: a triangle to the record the span walker takes.

The set-up sorts the vertices by y, computes the three edges' exact DDA
states at their first visible row and each channel's plane equation (depth
and three attributes), with every division in the log-space divider
(:mod:`hshade.hdl.divider`). Its model twin is :mod:`hshade.model.setup`,
which documents the arithmetic; ``docs/raster.md`` derives it.

Structure: a triangle pipeline (sort, differences, area, normalization)
holds each triangle for ``RASTER_LANES`` = 8 cycles while it issues eight
*lanes* into a lane pipeline, one per cycle, through **one divider** and one
set of multipliers (the lane map, :data:`.bundles.LANES`, and its table
in :mod:`.bundles`).

Lane 0's reciprocal is caught in a register at the step after the divider
for the lanes behind it; lanes 0 and 7 carry the triangle's own fields (x0,
the rows, the tag) in the place of an edge's. The lanes are gathered into
the record register, lane by lane. Both pipelines are global-stall: the
lanes advance when the record register is free or being taken, the triangle
steps when their last step is empty or has issued its last lane. A skid
register in front of the lanes' first step takes a lane while they stall,
so the triangle steps' enable does not wait for the lanes' one.

Each pipeline is a :class:`~hshade.hdl.pipeline.Stage` on its own enable:
the triangle's input is its step 0, the issued lane (the skid register's
output) the lane stage's. Values are read at a later step through the
builder (``stage[v]``, ``stage.at(v, k)``), which builds their delays, so
``TRIANGLE_STAGES`` and ``LANE_STAGES`` are the steps of the two stages'
outputs, read from a build (:func:`setup_stages`), and ``SETUP_LATENCY``
follows from them (:func:`setup_latency`). The reciprocal and its shift,
loaded when lane 0 passes and read by the lanes behind it, are registers
the builder holds, not places on a step.
"""

from functools import lru_cache
from types import SimpleNamespace

from amaranth.hdl import Module, Signal
from amaranth.lib import wiring, stream
from amaranth.lib.wiring import In, Out

from ...formats import RasterConfig, RASTER_LANES
from ..layouts import TILE_ORIGIN
from ..pipeline import Stage, measure
from .bundles import setup_bundles
from .gather import busy_count, gather
from .issue import issue_lanes, lane_counter
from .lanes import lane_steps
from .records import record_layout, screen_triangle_layout
from .triangle import triangle_steps


__all__ = ["TRIANGLE_STAGES", "LANE_STAGES", "SETUP_LATENCY", "setup_latency", "setup_stages",
           "build_setup", "TriangleSetup"]


def setup_latency(triangle_stages, lane_stages):
    """Cycles from a triangle taken to its record valid, with no stall, for
    triangle and lane stages of those latencies: the triangle steps, the
    lane stage's input register, the lane steps after it, the seven cycles
    by which the last lane is issued after the first, the record
    register. (Two stages on two enables: each knows its own steps, and
    this is how they follow each other.)"""
    return triangle_stages + 1 + lane_stages + (RASTER_LANES - 1) + 1


@lru_cache(maxsize=None)
def setup_stages(cfg):
    """``(TRIANGLE_STAGES, LANE_STAGES)`` of a configuration: the steps of
    the triangle stage's outputs (from the input at step 0) and of the lane
    stage's (from the issued lane at step 0), from a build on a throw-away
    module (:func:`~hshade.hdl.pipeline.measure`)."""
    def build(m):
        return build_setup(m, cfg, stream.Signature(screen_triangle_layout(cfg)).create(),
                           stream.Signature(record_layout(cfg)).create())
    built = measure(build)
    return built.triangle.latency, built.lanes.latency


def __getattr__(name):
    # the set-up's latency constants, built on first use, for the default
    # configuration (every configuration has the same steps:
    # tests/test_schedule.py)
    if name in ("TRIANGLE_STAGES", "LANE_STAGES", "SETUP_LATENCY"):
        triangle, lanes = setup_stages(RasterConfig())
        return {"TRIANGLE_STAGES": triangle, "LANE_STAGES": lanes,
                "SETUP_LATENCY": setup_latency(triangle, lanes)}[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class TriangleSetup(wiring.Component):
    """Triangle set-up for the scanline rasterizer: a triangle in, its
    record out (none for a triangle with no pixel to walk).

    Parameters
    ----------
    cfg : RasterConfig, or its parameters as keywords (the viewport
        ``width``, ``height``; ``tag_width``; ``attr_frac``; the divider's
        ``table_size``, ``log_frac``, ``mant_frac``; ``subpixel_bits``, the
        positions' fractional bits)
    ready_ahead : bool
        The consumer tells ``o.ready`` a cycle ahead, on ``o_ready_next``
        (the walker's record buffer can, :class:`~hshade.hdl.raster.SpanWalker`):
        the lanes' enable, which some 3,000 flip-flops read, is then a
        register loaded with its next value instead of logic after
        ``o.ready``. (The triangle steps' enable, ``i.ready``, is always
        such a register.)

    Members
    -------
    i : In(stream.Signature(screen_triangle_layout(cfg)))
        Three vertices (x, y, z, attr[3]) and a tag.
    o : Out(stream.Signature(record_layout(cfg)))
        The record, as :func:`hshade.model.setup.setup` computes it, in
        the tile's coordinates.
    origin : In(TILE_ORIGIN)
        The frame pixel at the tile's top-left corner (``x``, ``y``,
        0..2047), taken with each triangle: the set-up draws the
        ``width`` x ``height`` window of the frame there, as
        :func:`hshade.model.setup.setup` with that ``origin``.
    o_ready_next : In(1), with ``ready_ahead``
        ``o.ready`` on the next cycle, as a function of this cycle's state.
    busy : Out(1)
        A triangle is in the set-up.
    """
    def __init__(self, cfg=None, *, ready_ahead=False, **params):
        self.cfg = cfg = RasterConfig(**params) if cfg is None else cfg
        if not isinstance(ready_ahead, bool):
            raise TypeError(f"ready_ahead must be a bool, not {ready_ahead!r}")
        self.ready_ahead = ready_ahead
        members = {
            "i": In(stream.Signature(screen_triangle_layout(cfg))),
            "o": Out(stream.Signature(record_layout(cfg))),
            "origin": In(TILE_ORIGIN),
            "busy": Out(1),
        }
        if ready_ahead:
            members["o_ready_next"] = In(1)
        super().__init__(members)

    #: A triangle is taken every RASTER_LANES cycles at most.
    initiation_interval = RASTER_LANES

    @property
    def latency(self):
        """Cycles from a triangle taken to its record valid, with no stall
        (:func:`setup_latency` of the built stages)."""
        return setup_latency(*setup_stages(self.cfg))

    def elaborate(self, platform):
        m = Module()
        ready_next = self.o_ready_next if self.ready_ahead else None
        built = build_setup(m, self.cfg, self.i, self.o, origin=self.origin, platform=platform,
                            ready_next=ready_next)
        m.d.comb += self.busy.eq(built.busy)
        return m


def build_setup(m, cfg, tri_in, rec_out, *, origin=None, platform=None, ready_next=None):
    """Build the set-up into module ``m`` between streams ``tri_in``
    (triangles) and ``rec_out`` (records), with ``origin`` and
    ``ready_next`` as :class:`TriangleSetup`'s ``origin`` (None: the
    frame's (0, 0)) and ``o_ready_next`` (or None). Returns a
    namespace of ``busy``, the busy signal, and ``triangle`` and ``lanes``,
    the two :class:`~hshade.hdl.pipeline.Stage` objects (their latencies:
    :func:`setup_stages`; their schedules:
    :func:`~hshade.hdl.pipeline.schedule_of`)."""
    lay = setup_bundles(cfg)
    t_adv, l_adv = Signal(init=1, name="tri_adv"), Signal(init=1, name="lane_adv")
    tstage, lstage = Stage(m, t_adv, platform=platform), Stage(m, l_adv, platform=platform)

    if origin is None:
        origin = Signal(TILE_ORIGIN, name="no_origin")
    tri = triangle_steps(tstage, cfg, lay, tri_in, origin)

    issuer = lane_counter(m, tri, t_adv, l_adv, platform)
    m.d.comb += tri_in.ready.eq(t_adv)
    out = lane_steps(lstage, cfg, lay, issue_lanes(lstage, cfg, lay, tri, issuer))
    gather(m, cfg, rec_out, l_adv, out, ready_next, platform)
    busy = busy_count(m, tri_in, rec_out, tri, tstage.latency + lstage.latency // RASTER_LANES + 3)
    return SimpleNamespace(busy=busy, triangle=tstage, lanes=lstage)
