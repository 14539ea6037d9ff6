"""The shading module: commands in, shaded, depth-tested fragments out.

::

    cmd ─► decoder ─► vertex stage ─► rasterizer ─► pixel light unit ─► depth unit ─► frag
           (config,   (light passes,  (set-up with   (Phong: lit;        (z-buffer,
            clear,     H-test, mode)   the log-space  Gouraud/flat: the   colour buffer)
            read-out)                  divider, DDA)  colour passes)         └─► frame

Every pixel goes through the pixel light unit, which takes one every two
cycles (every cycle with ``pixel_interval=1``): Phong pixels are lit there,
Gouraud and flat pixels carry their interpolated colour past it in its
tag, so the order of fragments is the order of the commands in every mode,
and a pixel costs the unit's interval in every mode. With
``light_units=1`` that unit also lights the vertex stage's passes
(docs/shader.md, "Builds: rate and area"). The vertex stage, the rasterizer's set-up and the walker work on
different polygons at once, so polygon boundaries cost no idle cycles while
the pixel stage is busy.

Configuration, clear and read-out wait until everything before them has left
the pipeline (``status.busy`` low); triangles stream.

A frame larger than the buffers is drawn in tiles (docs/shader.md, "Tiles"):
a CLEAR command carries the frame pixel of the tile's top-left corner, the
rasterizer draws the buffers' window of the frame there, and fragments and
read-out carry frame coordinates.
"""

from functools import lru_cache
from types import SimpleNamespace

from amaranth.hdl import Cat, Module, Signal, Mux, unsigned
from amaranth.lib import enum, stream, wiring
from amaranth.lib.data import ArrayLayout, StructLayout, UnionLayout
from amaranth.lib.fifo import SyncFIFO
from amaranth.lib.wiring import In, Out

from ..formats import (DEFAULT_PIXEL_INTERVAL, FRAME_XY, READOUT_XY, INTENSITY, SCREEN_DEPTH,
                       RASTER_ATTRS, ShaderConfig)
from .depth import DepthCommand, DepthUnit
from .layouts import POLY_ID_WIDTH, TILE_ORIGIN, triangle_cmd_layout
from .light import CONFIG_LAYOUT, LightUnit
from .raster import Rasterizer
from .skid import SkidBuffer
from .vertex import VertexStage


__all__ = ["Op", "command_layout", "COMMAND_LAYOUT", "STATUS_LAYOUT", "PIXEL_INTERVAL",

           "fragment_out_layout",
           "FRAME_OUT_LAYOUT", "ShadingModule"]

#: Cycles per pixel at steady state by default: the pixel light unit's
#: initiation interval (six multipliers shared over two cycles).
PIXEL_INTERVAL = DEFAULT_PIXEL_INTERVAL


class Op(enum.Enum, shape=2):
    """What a command does (numbered as :data:`hshade.formats.OP_CODES`)."""
    CONFIG = 0      # load the light, the halfway vector and the material
    TRIANGLE = 1    # shade a triangle
    CLEAR = 2       # clear the buffers; start the tile at the body's origin
    READ_OUT = 3    # stream the buffers out on ``frame`` (and clear them, if the body says)


@lru_cache(maxsize=None)
def command_layout(subpixel_bits=0):
    """A command: ``op`` and its body, for vertex positions with
    ``subpixel_bits`` fractional bits."""
    return StructLayout({
        "op": Op,
        "body": UnionLayout({"config": CONFIG_LAYOUT,
                             "triangle": triangle_cmd_layout(subpixel_bits),
                             "clear": TILE_ORIGIN, "read_out": StructLayout({"clear": 1})}),
    })


#: The commands of a module with whole-pixel positions (the default).
COMMAND_LAYOUT = command_layout(0)

#: Counters (32 bits, wrapping) and the busy flag.
STATUS_LAYOUT = StructLayout({
    "busy": 1,
    "polygons": 32,          # triangles taken
    "phong_polygons": 32,    # of which shaded Phong
    "fragments": 32,         # fragments written (passed the depth test) since a clear
    "cycles": 32,            # cycles with "busy" high (each busy spell: the work, +1)
})


def fragment_out_layout(width, height):
    """A fragment of ``frag``, at its frame coordinates (the buffers'
    ``width`` and ``height`` do not change it)."""
    return StructLayout({
        "x": FRAME_XY.shape,
        "y": FRAME_XY.shape,
        "z": SCREEN_DEPTH.shape,
        "rgb": ArrayLayout(INTENSITY.shape, 3),
        "passed": 1,
        "phong": 1,
        "poly": unsigned(POLY_ID_WIDTH),
    })


#: A pixel of ``frame``: the buffers' pixel at its frame coordinates.
FRAME_OUT_LAYOUT = StructLayout({"x": READOUT_XY.shape, "y": READOUT_XY.shape,
                                 "z": SCREEN_DEPTH.shape, "rgb": ArrayLayout(INTENSITY.shape, 3)})


def _raster_tag():
    return StructLayout({"phong": 1, "poly": unsigned(POLY_ID_WIDTH)})


def _pixel_tag(raster_cfg):
    return StructLayout({
        "x": unsigned(raster_cfg.x_width), "y": unsigned(raster_cfg.y_width),
        "z": SCREEN_DEPTH.shape, "rgb": ArrayLayout(INTENSITY.shape, 3),
        "phong": 1, "poly": unsigned(POLY_ID_WIDTH),
    })


class ShadingModule(wiring.Component):
    """Flat, Gouraud, Phong and H-test shading with a Z-buffer.

    Parameters
    ----------
    cfg : ShaderConfig, or its parameters as keywords
        (:class:`hshade.formats.ShaderConfig`, whose defaults are the
        module's):
    width, height : int
        The buffers' size, a tile of the frame, 1..2048 (64 x 64).
    normalize : bool
        Renormalize interpolated normals in the pixel light unit (True).
    vertex_fifo : int
        Triangles that may wait in the vertex stage (16).
    subpixel_bits : int
        Fractional bits of the vertex positions, 0..8 (0: whole pixels).
    pixel_interval : int
        Cycles per pixel at steady state, 2 (the pixel light unit's six
        multipliers shared over two cycles) or 1 (its twelve-multiplier
        form). The same fragments and frames either way.
    light_units : int
        2: the vertex stage and the pixels each have a light unit. 1: one
        light unit, time-shared (the paper's form): the vertex stage's
        passes go first and pixels take the unit's other slots. That unit
        normalizes when ``normalize`` is set, so the vertex colours are
        its (``ShaderConfig.vertex_light``).
    diffuse_limit : int or Fraction
        The adaptive test's E, 0..255 LSB in whole thirds of an LSB
        (:data:`hshade.formats.DIFFUSE_LIMIT`, 19/3).

    Members
    -------
    cmd : In(stream.Signature(command_layout(subpixel_bits)))
    frag : Out(stream.Signature(fragment_out_layout(width, height)))
        Every fragment, in command order, with ``passed`` set if the depth
        test wrote it, ``phong`` if it was lit per pixel, and the id of its
        polygon (its index since reset, wrapping at 16 bits).
    frame : Out(stream.Signature(FRAME_OUT_LAYOUT))
        The buffers in raster order after a READ_OUT command, at frame
        coordinates (the tile's origin added; an edge tile's pixels past
        the frame keep theirs, which :data:`~hshade.formats.READOUT_XY`
        holds without a wrap).
    frame_last : Out(1)
        High with ``frame.valid`` on the READ_OUT's last pixel, the
        buffers' bottom-right one, wherever the tile lies.
    status : Out(STATUS_LAYOUT)
    """
    def __init__(self, cfg=None, **params):
        self.cfg = cfg = ShaderConfig.make(cfg, **params)
        width, height, normalize = cfg.width, cfg.height, cfg.normalize
        subpixel_bits, pixel_interval, light_units = (cfg.subpixel_bits, cfg.pixel_interval,
                                                      cfg.light_units)
        # the configuration's own rasterizer and depth unit, which the model
        # takes too; the tag is the layout carried through the rasterizer
        self.raster_cfg, self.depth_cfg = cfg.raster, cfg.depth
        assert self.raster_cfg.tag_width == _raster_tag().size
        self.width, self.height, self.normalize = width, height, normalize
        self.subpixel_bits, self.light_units = subpixel_bits, light_units
        self.command_layout = command_layout(subpixel_bits)
        # one light unit: its tag has a bit more, set on the vertex passes
        self.pixel_light = LightUnit(normalize=normalize, per_cycle=pixel_interval == 1,
                                     tag_width=_pixel_tag(self.raster_cfg).size
                                     + (light_units == 1))
        self.vertex = VertexStage(fifo_depth=cfg.vertex_fifo, subpixel_bits=subpixel_bits,
                                  shared_light=self.pixel_light if light_units == 1 else None,
                                  diffuse_limit=cfg.diffuse_limit)
        self.raster = Rasterizer(width=width, height=height, tag_width=self.raster_cfg.tag_width,
                                 subpixel_bits=subpixel_bits)
        self.depth = DepthUnit(width=width, height=height)
        super().__init__({
            "cmd": In(stream.Signature(self.command_layout)),
            "frag": Out(stream.Signature(fragment_out_layout(width, height))),
            "frame": Out(stream.Signature(FRAME_OUT_LAYOUT)),
            "frame_last": Out(1),
            "status": Out(STATUS_LAYOUT),
        })

    @property
    def pixel_interval(self):
        """Cycles per pixel at steady state: the pixel light unit's rate."""
        return self.pixel_light.initiation_interval

    @property
    def multipliers(self):
        """The light units' multipliers: six per unit shared over two
        cycles, twelve per unit of one normal a cycle."""
        units = [self.pixel_light] + ([self.vertex.light] if self.vertex.own_light else [])
        return sum(12 if unit.cfg.per_cycle else 6 for unit in units)

    def elaborate(self, platform):
        m = Module()
        parts = self._blocks(m)
        config = Signal(CONFIG_LAYOUT, name="config")
        origin = Signal(TILE_ORIGIN, name="tile_origin")
        m.d.comb += [parts.vertex.setup.eq(config), parts.light.setup.eq(config),
                     parts.raster.origin.eq(origin)]
        busy = self._busy(m, parts)
        self._decoder(m, parts, config, busy)
        self._tile(m, origin, busy)
        self._vertex_to_raster(m, parts)
        pixel = self._raster_to_light(m, parts)
        if self.light_units == 1:
            self._share_light(m, parts, pixel)
        else:
            wiring.connect(m, pixel, parts.light.i)
        self._light_to_depth(m, parts)
        self._outputs(m, parts, origin)
        return m

    def _blocks(self, m):
        """The units and the register slices between them."""
        m.submodules.vertex = vertex = self.vertex
        m.submodules.raster = raster = self.raster
        m.submodules.pixel_light = light = self.pixel_light
        m.submodules.depth = depth = self.depth
        # register slices where the ready path would otherwise run from the
        # depth unit through the pixel light unit into the rasterizer, and
        # from the rasterizer's set-up into the vertex stage's FIFO: units
        # that the placer puts apart (docs/timing.md)
        m.submodules.tri_skid = tri_skid = SkidBuffer(shape=vertex.o.payload.shape())
        wiring.connect(m, vertex.o, tri_skid.i)
        m.submodules.raster_skid = raster_skid = SkidBuffer(shape=raster.o.payload.shape())
        m.submodules.lit_skid = lit_skid = SkidBuffer(shape=light.o.payload.shape())
        wiring.connect(m, raster.o, raster_skid.i)
        if self.light_units == 2:
            wiring.connect(m, light.o, lit_skid.i)
        # the polygon ids and Phong bits of the fragments inside the depth
        # unit (it keeps their order and emits one result per fragment)
        m.submodules.poly_fifo = poly_fifo = SyncFIFO(width=1 + POLY_ID_WIDTH, depth=4)
        return SimpleNamespace(vertex=vertex, raster=raster, light=light, depth=depth,
                               tri_skid=tri_skid, raster_skid=raster_skid, lit_skid=lit_skid,
                               poly_fifo=poly_fifo)

    def _busy(self, m, parts):
        """``status.busy`` and its cycle counter; returns the busy register."""
        light, status = parts.light, self.status
        light_inside = Signal(range(light.latency + 2), name="pixel_light_inside")
        m.d.sync += light_inside.eq(light_inside + (light.i.valid & light.i.ready)
                                    - (light.o.valid & light.o.ready))
        inside = Signal(name="pipeline_inside")
        m.d.comb += inside.eq(parts.vertex.busy | parts.tri_skid.busy | parts.raster.busy
                              | parts.raster_skid.busy | (light_inside != 0)
                              | parts.lit_skid.busy | parts.poly_fifo.r_rdy
                              | parts.depth.busy | self.frame.valid)
        # ``busy`` is that OR over every block, registered: the command
        # decoder's ready and the config register's enable hang on it, and
        # combinational it was the module's critical path. A command that
        # brings work in is inside on the next cycle, so the register takes
        # it in too: busy is high on every cycle with work inside, and low
        # one cycle after the last.
        op = self.cmd.payload.op
        brings_work = (op == Op.TRIANGLE) | (op == Op.CLEAR) | (op == Op.READ_OUT)
        busy = Signal(name="pipeline_busy")
        m.d.sync += busy.eq(inside | (self.cmd.valid & self.cmd.ready & brings_work))
        m.d.comb += status.busy.eq(busy)
        with m.If(busy):
            m.d.sync += status.cycles.eq(status.cycles + 1)
        return busy

    def _decoder(self, m, parts, config, busy):
        """Commands to the vertex stage (triangles), the configuration
        register and the depth unit (clear, read-out)."""
        vertex, depth, status = parts.vertex, parts.depth, self.status
        cmd = self.cmd.payload
        is_tri = cmd.op == Op.TRIANGLE
        is_buffer_op = (cmd.op == Op.CLEAR) | (cmd.op == Op.READ_OUT)
        tri = cmd.body.triangle
        poly = Signal(POLY_ID_WIDTH, name="next_poly")
        m.d.comb += [
            vertex.i.payload.v.eq(tri.v),
            vertex.i.payload.face.eq(tri.face),
            vertex.i.payload.mode.eq(tri.mode),
            vertex.i.payload.poly.eq(poly),
            vertex.i.valid.eq(self.cmd.valid & is_tri),
            depth.cmd.valid.eq(self.cmd.valid & is_buffer_op & ~busy),
            depth.cmd.payload.eq(Mux(cmd.op == Op.CLEAR, DepthCommand.CLEAR,
                                     Mux(cmd.body.read_out.clear, DepthCommand.READ_OUT_CLEAR,
                                         DepthCommand.READ_OUT))),
        ]
        with m.Switch(cmd.op):
            with m.Case(Op.TRIANGLE):
                m.d.comb += self.cmd.ready.eq(vertex.i.ready)
            with m.Case(Op.CONFIG):
                m.d.comb += self.cmd.ready.eq(~busy)
            with m.Default():
                m.d.comb += self.cmd.ready.eq(depth.cmd.ready & ~busy)
        # each kind's take written out, not as cmd.ready & its op: the
        # configuration register's enable (264 flip-flops) then does
        # not wait on the depth unit's ready, which only buffer commands
        # need (a long path from the depth unit's mode, docs/timing.md)
        with m.If(self.cmd.valid & is_tri & vertex.i.ready):
            m.d.sync += [poly.eq(poly + 1), status.polygons.eq(status.polygons + 1)]
        with m.If(self.cmd.valid & (cmd.op == Op.CONFIG) & ~busy):
            m.d.sync += config.eq(cmd.body.config)

    def _tile(self, m, origin, busy):
        """The tile's origin, from the body of a CLEAR command. A clear is
        taken only with the pipeline empty, so every triangle after it,
        and no triangle before it, is drawn in the new tile."""
        cmd = self.cmd.payload
        with m.If(self.cmd.valid & (cmd.op == Op.CLEAR) & self.cmd.ready):
            m.d.sync += origin.eq(cmd.body.clear)

    def _vertex_to_raster(self, m, parts):
        """Lit triangles to the rasterizer: normals for Phong, colours
        otherwise, the Phong bit and polygon id in the tag."""
        tri_skid, raster = parts.tri_skid, parts.raster
        done = tri_skid.o.payload
        tag = Signal(_raster_tag(), name="raster_tag")
        m.d.comb += [
            raster.i.valid.eq(tri_skid.o.valid),
            tri_skid.o.ready.eq(raster.i.ready),
            tag.phong.eq(done.phong), tag.poly.eq(done.tri.poly),
            raster.i.payload.tag.eq(tag.as_value()),
        ]
        for k in range(3):
            v = raster.i.payload.v[k]
            m.d.comb += [v.x.eq(done.tri.v[k].x), v.y.eq(done.tri.v[k].y),
                         v.z.eq(done.tri.v[k].z)]
            for c in range(RASTER_ATTRS):
                m.d.comb += v.attr[c].eq(Mux(done.phong, done.tri.v[k].normal[c],
                                             done.rgb[k][c]))
        with m.If(tri_skid.o.valid & tri_skid.o.ready & done.phong):
            m.d.sync += self.status.phong_polygons.eq(self.status.phong_polygons + 1)

    def _raster_to_light(self, m, parts):
        """Fragments as the pixel light unit's input: a Phong fragment's
        normal to be lit, every fragment's position, depth and colour in
        the tag. Returns that stream (in the light unit's input layout)."""
        raster_skid, light = parts.raster_skid, parts.light
        frag = raster_skid.o.payload
        frag_tag = Signal(_raster_tag(), name="frag_tag")
        pixel = Signal(_pixel_tag(self.raster_cfg), name="pixel_tag")
        to_light = stream.Signature(light.i.payload.shape()).create(path=("pixel_in",))
        m.d.comb += [frag_tag.as_value().eq(frag.tag),
                     pixel.x.eq(frag.x), pixel.y.eq(frag.y), pixel.z.eq(frag.z),
                     pixel.phong.eq(frag_tag.phong), pixel.poly.eq(frag_tag.poly)]
        for c in range(3):
            a = frag.attr[c]
            # the rasterizer keeps an interpolated value within its vertices'
            # range: a colour stays in 0..255
            m.d.comb += [pixel.rgb[c].eq(a[:INTENSITY.width]),
                         to_light.payload.normal[c].eq(Mux(frag_tag.phong, a, 0))]
        m.d.comb += [to_light.payload.tag.eq(pixel.as_value()),
                     to_light.valid.eq(raster_skid.o.valid),
                     raster_skid.o.ready.eq(to_light.ready)]
        return to_light

    def _share_light(self, m, parts, pixel):
        """One light unit for the vertex stage's passes and the pixels.

        A pass goes in first when both wait: a polygon's passes then run
        ahead of its pixels, and the pixels of the polygons before it fill
        the unit's other slots. The tag's top bit marks a pass, whose
        result goes back to the vertex stage (which has room for it); a
        pixel's goes on to the depth unit."""
        vertex, light, lit_skid = parts.vertex, parts.light, parts.lit_skid
        req, res = vertex.light_req, vertex.light_res
        pass_bit = len(light.i.payload.tag) - 1
        m.d.comb += [
            light.i.valid.eq(req.valid | pixel.valid),
            light.i.payload.normal.eq(Mux(req.valid, req.payload.normal.as_value(),
                                          pixel.payload.normal.as_value())),
            light.i.payload.tag.eq(Cat(pixel.payload.tag[:pass_bit], req.valid)),
            req.ready.eq(light.i.ready),
            pixel.ready.eq(light.i.ready & ~req.valid),
        ]
        out = light.o
        is_pass = out.payload.tag[pass_bit]
        m.d.comb += [
            res.valid.eq(out.valid & is_pass),
            res.payload.rgb.eq(out.payload.rgb), res.payload.highlight.eq(out.payload.highlight),
            lit_skid.i.valid.eq(out.valid & ~is_pass),
            lit_skid.i.payload.eq(out.payload),
            out.ready.eq(Mux(is_pass, res.ready, lit_skid.i.ready)),
        ]

    def _light_to_depth(self, m, parts):
        """Shaded pixels to the depth unit (the lit colour for Phong, the
        interpolated one otherwise); their Phong bit and polygon id wait in
        the FIFO beside it."""
        lit_skid, depth, poly_fifo = parts.lit_skid, parts.depth, parts.poly_fifo
        lit = lit_skid.o.payload
        done_px = Signal(_pixel_tag(self.raster_cfg), name="lit_tag")
        m.d.comb += done_px.as_value().eq(lit.tag[:done_px.shape().size])
        m.d.comb += [depth.i.payload.x.eq(done_px.x), depth.i.payload.y.eq(done_px.y),
                     depth.i.payload.z.eq(done_px.z)]
        for c in range(3):
            m.d.comb += depth.i.payload.rgb[c].eq(Mux(done_px.phong, lit.rgb[c], done_px.rgb[c]))
        m.d.comb += [
            depth.i.valid.eq(lit_skid.o.valid & poly_fifo.w_rdy),
            lit_skid.o.ready.eq(depth.i.ready & poly_fifo.w_rdy),
            poly_fifo.w_en.eq(depth.i.valid & depth.i.ready),
            poly_fifo.w_data.eq(Cat(done_px.phong, done_px.poly)),
        ]

    def _outputs(self, m, parts, origin):
        """The depth unit's results, joined with their Phong bit and polygon
        id, to ``frag``; its read-out to ``frame``; both at frame
        coordinates."""
        depth, poly_fifo = parts.depth, parts.poly_fifo
        res = depth.o.payload
        out = self.frag.payload
        m.d.comb += [
            out.x.eq(res.x + origin.x), out.y.eq(res.y + origin.y),
            out.z.eq(res.z), out.rgb.eq(res.rgb),
            out.passed.eq(res.passed), out.phong.eq(poly_fifo.r_data[0]),
            out.poly.eq(poly_fifo.r_data[1:]),
            self.frag.valid.eq(depth.o.valid & poly_fifo.r_rdy),
            depth.o.ready.eq(self.frag.ready & poly_fifo.r_rdy),
            poly_fifo.r_en.eq(self.frag.valid & self.frag.ready),
            self.status.fragments.eq(depth.written),
        ]
        pixel, frame = depth.frame.payload, self.frame.payload
        # the end from the buffers' own coordinates: the frame's depend on
        # where the tile lies
        m.d.comb += self.frame_last.eq((pixel.x == self.width - 1)
                                       & (pixel.y == self.height - 1))
        m.d.comb += [frame.x.eq(pixel.x + origin.x), frame.y.eq(pixel.y + origin.y),
                     frame.z.eq(pixel.z), frame.rgb.eq(pixel.rgb),
                     self.frame.valid.eq(depth.frame.valid),
                     depth.frame.ready.eq(self.frame.ready)]
