"""Vertex stage: the per-polygon light passes, the H-test and the mode.

For each triangle the stage lights the normals its mode needs through its own
light unit (the *vertex* light unit; the pixel stage has another):

=========  ======================  =========================================
mode       passes                  the polygon is rasterized with
=========  ======================  =========================================
flat       1 (the face normal)     that colour at all three vertices
gouraud    3 (vertex normals)      the three vertex colours
phong      0                       the vertex normals, lit per pixel
htest      3 (vertex normals)      Phong if any vertex has N.H > T (Eq. 2),
                                   else Gouraud with the colours just lit
adaptive   4 (vertex normals, the  Phong as htest, or if the centroid's colour
           centroid normal)        differs from the mean of the vertices' by
                                   more than ``diffuse_limit`` in a channel;
                                   else Gouraud with the vertex colours
=========  ======================  =========================================

so an H-test polygon that stays Gouraud reuses its test passes as its vertex
intensities, as in the paper, at no extra pass. The adaptive test adds the
pass the H-test cannot make: Gouraud shades the centroid with the mean of
the vertex colours, and a fourth pass lights the centroid's normal (the
command's ``face`` field carries it, normalized by the host), so their
difference is Gouraud's error there, diffuse and specular
(docs/quality.md, "The adaptive test"). Triangles wait in a FIFO
while their passes are in the light unit; the collector pairs each result
with the oldest waiting triangle.
"""

from types import SimpleNamespace

from amaranth.hdl import Module, Signal, Mux, unsigned
from amaranth.lib import wiring, stream
from amaranth.lib.data import ArrayLayout, StructLayout
from amaranth.lib.fifo import SyncFIFO, SyncFIFOBuffered
from amaranth.lib.wiring import In, Out

from ..formats import (DIFFUSE_LIMIT, INTENSITY, LightConfig, check_diffuse_limit,
                       diffuse_limit_thirds)
from .layouts import Mode, PASSES, passes_of, triangle_layout
from .light import CONFIG_LAYOUT, LightUnit
from .pipeline import can_take, payload_register


__all__ = ["VertexStage", "vertex_out_layout", "VERTEX_OUT_LAYOUT", "FIFO_LATENCY"]


def vertex_out_layout(subpixel_bits=0):
    """A triangle with its vertex colours and the Phong/Gouraud decision."""
    return StructLayout({
        "tri": triangle_layout(subpixel_bits),
        "rgb": ArrayLayout(ArrayLayout(INTENSITY.shape, 3), 3),
        "phong": 1,
    })


#: :func:`vertex_out_layout` of whole-pixel positions.
VERTEX_OUT_LAYOUT = vertex_out_layout(0)


#: Cycles from an entry written into an empty ``SyncFIFOBuffered`` (the
#: stage's FIFO) to it readable: the plain ``SyncFIFO`` has it readable the
#: next cycle, and the buffered one, whose read port is a register, a cycle
#: later (Amaranth's documentation of the class).
FIFO_LATENCY = 2

#: The most light passes of a polygon, and the index of the adaptive test's
#: centroid pass (after the three vertex passes).
MAX_PASSES = max(PASSES.values())
CENTROID_PASS = 3

#: The same for the plain ``SyncFIFO`` that the light unit's results wait
#: in.
RESULT_FIFO_LATENCY = 1


class VertexStage(wiring.Component):
    """Light passes and the H-test, per triangle.

    Parameters
    ----------
    fifo_depth : int
        Triangles that may wait for their passes (enough to cover the light
        unit's latency at one flat triangle per two cycles).
    light_params : dict
        Passed to the vertex :class:`~hshade.hdl.light.LightUnit`.
    subpixel_bits : int
        Fractional bits of the vertex positions (carried through).
    shared_light : LightUnit or None
        None: the stage builds its own light unit. A unit: the stage lights
        its passes through that unit, which its owner builds and shares
        (``ShadingModule(light_units=1)``), over ``light_req`` and
        ``light_res``, with at most :attr:`result_slots` passes out at once.

    Members
    -------
    i : In(stream.Signature(triangle_layout(subpixel_bits)))
    o : Out(stream.Signature(vertex_out_layout(subpixel_bits)))
    setup : In(CONFIG_LAYOUT)
        The light unit's configuration (``config`` would be a Verilog keyword).
    busy : Out(1)
        A triangle is in the stage.
    light_req : Out(stream.Signature(LightUnit.in_layout(LightConfig()))), with shared_light
        The passes' normals, to the shared unit.
    light_res : In(stream.Signature(LightUnit.out_layout(LightConfig()))), with shared_light
        Their results (colour, highlight), in order. Always ready: a pass
        is asked for only with room for its result.
    """
    def __init__(self, *, fifo_depth=16, light_params=None, subpixel_bits=0, shared_light=None,
                 diffuse_limit=DIFFUSE_LIMIT):
        if isinstance(fifo_depth, bool) or not isinstance(fifo_depth, int) or fifo_depth < 2:
            raise ValueError(f"fifo_depth must be an integer of at least 2, not {fifo_depth!r}")
        check_diffuse_limit(diffuse_limit)
        self.diffuse_limit = diffuse_limit
        if shared_light is not None and not isinstance(shared_light, LightUnit):
            raise TypeError(f"shared_light must be a LightUnit or None, not {shared_light!r}")
        if shared_light is not None and light_params:
            raise ValueError("light_params configure the stage's own light unit; "
                             "a stage with shared_light has none")
        self.fifo_depth = fifo_depth
        self.own_light = shared_light is None
        # the unit that lights the passes: the stage's own, or one that its
        # owner builds and shares (the stage reads only its timing)
        self.light = LightUnit(**(light_params or {})) if shared_light is None else shared_light
        self.tri_layout = triangle_layout(subpixel_bits)
        members = {
            "i": In(stream.Signature(self.tri_layout)),
            "o": Out(stream.Signature(vertex_out_layout(subpixel_bits))),
            "setup": In(CONFIG_LAYOUT),
            "busy": Out(1),
        }
        if not self.own_light:
            members["light_req"] = Out(stream.Signature(LightUnit.in_layout(LightConfig())))
            members["light_res"] = In(stream.Signature(LightUnit.out_layout(LightConfig())))
        super().__init__(members)

    @property
    def result_slots(self):
        """With ``shared_light``: the passes that may be in the shared light
        unit or waiting in the result FIFO at once. A pass is asked for only
        with a slot free, so a result is never refused, and the shared unit
        never stalls on the vertex stage (its pixels would wait behind a
        result that waits for the rasterizer, which waits for the pixels).
        Enough slots for passes one per initiation interval through the
        whole latency, and the two cycles a result takes to free its slot."""
        light = self.light
        return -(-light.latency // light.initiation_interval) + 2

    def latency_of(self, mode):
        """Cycles from a triangle of ``mode`` (a :class:`Mode` or its value)
        taken by an idle stage to it valid on ``o``, with no stall and no
        wait for the light unit's phase (``tests/test_schedule.py``
        measures it in every mode).

        Without a light pass (Phong) the triangle is in the FIFO
        (:data:`FIFO_LATENCY`), then the output register. With ``n``
        passes: the triangle into the sequencer's register, which offers the
        first pass to the light unit the cycle after; the other passes one
        per initiation interval; the light unit's latency; the result in
        the result FIFO (:data:`RESULT_FIFO_LATENCY`), after the stage's own
        light unit or a shared one; the collector counts the last result;
        the output register."""
        n = PASSES[Mode(mode)]
        light = self.light
        results = light.latency + RESULT_FIFO_LATENCY
        passes = 1 + (n - 1) * light.initiation_interval + results + 1 if n else 0
        return max(FIFO_LATENCY, passes) + 1

    def elaborate(self, platform):
        m = Module()
        m.submodules.fifo = fifo = SyncFIFOBuffered(width=self.tri_layout.size,
                                                    depth=self.fifo_depth)
        if self.own_light:
            m.submodules.light = light = self.light
            m.d.comb += light.setup.eq(self.setup)
            requests, results, slot_free = light.i, self._own_results(m, light), 1
        else:
            requests = self.light_req
            results, slot_free = self._result_fifo(m)
        take = self._sequencer(m, requests, slot_free, fifo)
        head = self._collector(m, results, fifo)
        self._output(m, fifo, head)
        self._busy(m, take)
        return m

    @staticmethod
    def _through_fifo(m, source, layout, depth):
        """The stream ``source`` of ``layout`` through a ``SyncFIFO`` of
        ``depth``, whose ``w_rdy`` (from its level register) is the
        source's ready. Returns the FIFO's read side as a stream."""
        m.submodules.result_fifo = fifo = SyncFIFO(width=layout.size, depth=depth)
        results = stream.Signature(layout).flip().create(path=("results",))
        m.d.comb += [fifo.w_en.eq(source.valid), fifo.w_data.eq(source.payload),
                     source.ready.eq(fifo.w_rdy),
                     results.valid.eq(fifo.r_rdy), results.payload.eq(fifo.r_data),
                     fifo.r_en.eq(results.ready)]
        return results

    def _own_results(self, m, light):
        """The own light unit's results, through a two-entry result FIFO:
        the collector takes a result only while the FIFO's head still needs
        one, a decision from the head's mode, which without the FIFO would
        reach the unit's stall enable, and through it the sequencer, in one
        cycle (the module's critical path on both placer seeds)."""
        return self._through_fifo(m, light.o, LightUnit.out_layout(light.cfg), 2)

    def _result_fifo(self, m):
        """With a shared light unit: the FIFO its results wait in, and the
        count of slots taken (passes asked for, not yet read out of it).
        Returns the FIFO's read side as a stream and whether a slot is
        free."""
        slots = self.result_slots
        results = self._through_fifo(m, self.light_res, LightUnit.out_layout(LightConfig()),
                                     slots)
        taken = Signal(range(slots + 1), name="slots_taken")
        asked = self.light_req.valid & self.light_req.ready
        m.d.sync += taken.eq(taken + asked - (results.valid & results.ready))
        return results, taken != slots

    def _sequencer(self, m, to_light, slot_free, fifo):
        """The triangle taken into the FIFO and the sequencer's register,
        whose passes' normals go one by one to the light unit on
        ``to_light`` (which registers its multipliers' operands itself), a
        pass while ``slot_free``. Returns the take."""
        cur = Signal(self.tri_layout, name="seq_tri", reset_less=True)
        left = Signal(range(MAX_PASSES + 1), name="seq_passes_left")
        index = Signal(range(MAX_PASSES), name="seq_index")
        take = Signal()
        m.d.comb += [
            take.eq(self.i.valid & (left == 0) & fifo.w_rdy),
            self.i.ready.eq((left == 0) & fifo.w_rdy),
            fifo.w_en.eq(take),
            fifo.w_data.eq(self.i.payload.as_value()),
        ]
        with m.If(take):
            m.d.sync += [cur.eq(self.i.payload), left.eq(passes_of(self.i.payload.mode)),
                         index.eq(0)]
        # the face field's normal: flat's only pass, adaptive's last
        face_pass = (cur.mode == Mode.FLAT) | (index == CENTROID_PASS)
        asking = (left != 0) & slot_free
        push = asking & to_light.ready
        m.d.comb += to_light.valid.eq(asking)
        for k in range(3):
            vertex_normal = Mux(index == 0, cur.v[0].normal[k],
                                Mux(index == 1, cur.v[1].normal[k], cur.v[2].normal[k]))
            m.d.comb += to_light.payload.normal[k].eq(Mux(face_pass, cur.face[k], vertex_normal))
        with m.If(push):
            m.d.sync += [left.eq(left - 1), index.eq(index + 1)]
        return take

    def _collector(self, m, results, fifo):
        """The light unit's ``results`` for the oldest waiting triangle (the
        FIFO's head): its colours, whether a vertex pass saw a highlight,
        and for the adaptive test the sum of the vertex colours and three
        times the centroid's, per channel (:meth:`_far_from_mean` compares
        them from these registers: a comparison on the light unit's output
        would cross the chip in the cycle a result arrives)."""
        sums = ArrayLayout(unsigned(INTENSITY.width + 2), 3)
        head = SimpleNamespace(tri=Signal(self.tri_layout, name="head_tri"),
                               got=Signal(range(MAX_PASSES + 1), name="head_results"),
                               rgb=Signal(ArrayLayout(ArrayLayout(INTENSITY.shape, 3), 3),
                                          name="head_rgb", reset_less=True),
                               highlight=Signal(name="head_highlight"),
                               vertex_sum=Signal(sums, name="head_vertex_sum"),
                               centroid3=Signal(sums, name="head_centroid3", reset_less=True))
        m.d.comb += head.tri.as_value().eq(fifo.r_data)
        need = passes_of(head.tri.mode)
        head.complete = fifo.r_rdy & (head.got == need)
        m.d.comb += results.ready.eq(fifo.r_rdy & (head.got != need))
        with m.If(results.valid & results.ready):
            m.d.sync += head.got.eq(head.got + 1)
            rgb = results.payload.rgb
            with m.If(head.got == CENTROID_PASS):
                m.d.sync += [head.centroid3[c].eq(rgb[c] + (rgb[c] << 1)) for c in range(3)]
            with m.Else():
                m.d.sync += [head.vertex_sum[c].eq(head.vertex_sum[c] + rgb[c])
                             for c in range(3)]
                with m.If(results.payload.highlight):
                    m.d.sync += head.highlight.eq(1)
            for k in range(3):
                # (an If per index rather than a Switch, whose Verilog case
                # without a default Verilator flags as incomplete)
                with m.If(head.got == k):
                    m.d.sync += head.rgb[k].eq(results.payload.rgb)
        return head

    def _far_from_mean(self, head):
        """Whether the centroid's colour differs from the mean of the three
        vertex colours by more than ``diffuse_limit`` in a channel: exact,
        in thirds of an LSB, |3 c - (c0 + c1 + c2)| > 3 E, with no division."""
        limit = diffuse_limit_thirds(self.diffuse_limit)
        far = []
        for c in range(3):
            diff = head.centroid3[c] - head.vertex_sum[c]
            far.append((diff > limit) | (diff < -limit))
        return far[0] | far[1] | far[2]

    def _output(self, m, fifo, head):
        """The complete head triangle into the output register, with its
        colours (flat: the one pass's at every vertex) and its Phong bit."""
        out = payload_register(m, self.o.payload, name="out")
        emit = head.complete & can_take(self.o)
        m.d.comb += fifo.r_en.eq(emit)
        with m.If(self.o.valid & self.o.ready):
            m.d.sync += self.o.valid.eq(0)
        with m.If(emit):
            mode = head.tri.mode
            tested = (mode == Mode.HTEST) | (mode == Mode.ADAPTIVE)
            phong = ((mode == Mode.PHONG) | (tested & head.highlight)
                     | ((mode == Mode.ADAPTIVE) & self._far_from_mean(head)))
            m.d.sync += [
                self.o.valid.eq(1),
                out.tri.eq(head.tri),
                out.phong.eq(phong),
                head.got.eq(0),
                head.highlight.eq(0),
            ] + [head.vertex_sum[c].eq(0) for c in range(3)]
            for k in range(3):
                m.d.sync += out.rgb[k].eq(Mux(mode == Mode.FLAT, head.rgb[0], head.rgb[k]))

    def _busy(self, m, take):
        """Triangles inside: taken and not yet handed on. The count takes a
        triangle in a cycle late, from a register (busy covers that cycle
        with it), so that ``take``, which loads the sequencer's triangle and
        the FIFO, does not reach the counter's carry chain, a path from the
        command's decoding that set the whole module's clock."""
        took = Signal(name="took")
        inside = Signal(range(self.fifo_depth + 2), name="inside")
        handed = self.o.valid & self.o.ready
        m.d.sync += [took.eq(take), inside.eq(inside + took - handed)]
        m.d.comb += self.busy.eq((inside != 0) | took)
