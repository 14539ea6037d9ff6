"""Depth test and on-chip depth and colour buffers.

A fragment (x, y, z, rgb) is written when its depth is *less than* the
buffer's at its pixel (an equal depth fails: the first fragment drawn at a
depth keeps the pixel). Every fragment comes out again with a ``passed`` flag.
The buffers are ``lib.memory.Memory`` blocks of width x height words, one
read and one write port each (a simple dual-port RAM).

Pipeline (global stall): a fragment's depth is read when it is taken; one
step later it is compared and, if it passes, written, while the next
fragment is read. The depth read port is transparent to the write port, so a
fragment right behind another at the same pixel reads the depth just
written: back-to-back fragments at one pixel need no stall.

Commands, taken when no fragment is being tested: *clear* writes the
farthest depth and ``clear_rgb`` to every pixel (width x height cycles) and
zeroes the counter of written fragments; *read out* streams every pixel's
depth and colour on ``frame`` in raster order. Fragments wait meanwhile.
"""

from amaranth.hdl import Module, Signal, Mux, unsigned
from amaranth.lib import enum, wiring, stream
from amaranth.lib.data import StructLayout, ArrayLayout
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from ..formats import DepthConfig, SCREEN_DEPTH, INTENSITY
from .pipeline import can_take, payload_register


__all__ = ["DepthCommand", "depth_in_layout", "depth_out_layout", "frame_layout", "DepthUnit"]


class DepthCommand(enum.Enum, shape=1):
    CLEAR = 0
    READ_OUT = 1


def depth_in_layout(cfg):
    return StructLayout({"x": unsigned(cfg.x_width), "y": unsigned(cfg.y_width),
                         "z": SCREEN_DEPTH.shape, "rgb": ArrayLayout(INTENSITY.shape, 3)})


def depth_out_layout(cfg):
    return StructLayout({"x": unsigned(cfg.x_width), "y": unsigned(cfg.y_width),
                         "z": SCREEN_DEPTH.shape, "rgb": ArrayLayout(INTENSITY.shape, 3),
                         "passed": 1})


def frame_layout(cfg):
    return StructLayout({"x": unsigned(cfg.x_width), "y": unsigned(cfg.y_width),
                         "z": SCREEN_DEPTH.shape, "rgb": ArrayLayout(INTENSITY.shape, 3)})


class _Mode(enum.Enum, shape=2):
    RUN = 0
    CLEAR = 1
    READ_OUT = 2


class DepthUnit(wiring.Component):
    """Less-than depth test with depth and colour buffers.

    Parameters (keyword-only; see :class:`hshade.formats.DepthConfig`)
    ----------
    width, height : buffer size in pixels (default 64 x 64)
    clear_rgb : colour written by a clear, 0xRRGGBB (0)
    count_width : bits of the ``written`` counter (32)

    Members
    -------
    i : In(stream.Signature(depth_in_layout(cfg)))
        Fragments: x, y, z (SCREEN_DEPTH), rgb[3] (INTENSITY). A fragment
        outside the buffer is not written (and does not wrap).
    o : Out(stream.Signature(depth_out_layout(cfg)))
        Every fragment, in order, with ``passed`` set if it was written.
    cmd : In(stream.Signature(DepthCommand))
        ``CLEAR`` or ``READ_OUT``.
    frame : Out(stream.Signature(frame_layout(cfg)))
        The buffers in raster order, after ``READ_OUT``.
    written : Out(count_width)
        Fragments written since the last clear (wraps), counted the cycle
        after each write.
    busy : Out(1)
        A command is running.
    """
    def __init__(self, **params):
        self.cfg = cfg = DepthConfig(**params)
        super().__init__({
            "i": In(stream.Signature(depth_in_layout(cfg))),
            "o": Out(stream.Signature(depth_out_layout(cfg))),
            "cmd": In(stream.Signature(DepthCommand)),
            "frame": Out(stream.Signature(frame_layout(cfg))),
            "written": Out(cfg.count_width),
            "busy": Out(1),
        })

    #: Cycles from a fragment taken to its result valid, with no stall.
    latency = 3

    def elaborate(self, platform):
        m = Module()
        cfg = self.cfg
        size = cfg.size
        m.submodules.zbuf = depth_mem = Memory(shape=SCREEN_DEPTH.shape, depth=size,
                                               init=[cfg.clear_depth] * size)
        m.submodules.cbuf = colour_mem = Memory(shape=24, depth=size, init=[cfg.clear_rgb] * size)
        depth_w = depth_mem.write_port()
        depth_r = depth_mem.read_port()
        colour_w = colour_mem.write_port()
        colour_r = colour_mem.read_port()

        mode = Signal(_Mode, name="mode")
        addr = Signal(range(size + 1), name="cmd_addr")      # clear / read-out address
        cx = Signal(range(cfg.width), name="cmd_x")
        cy = Signal(range(cfg.height), name="cmd_y")
        xy_layout = StructLayout({"x": unsigned(cfg.x_width), "y": unsigned(cfg.y_width)})

        # -- fragments: A (depth read), B (compare, write), output ---------
        adv = can_take(self.o)
        frag = self.i.payload
        take = self.i.valid & self.i.ready
        m.d.comb += self.i.ready.eq(adv & (mode == _Mode.RUN) & ~self.cmd.valid)
        a_valid, b_valid = Signal(name="read_valid"), Signal(name="test_valid")
        # the fragments' registers are data, without reset (hdl.pipeline.Stage)
        data = dict(reset_less=True)
        a, b = (Signal(depth_in_layout(cfg), name="read_frag", **data),
                Signal(depth_in_layout(cfg), name="test_frag", **data))
        a_addr, b_addr = (Signal(range(size), name="read_addr", **data),
                          Signal(range(size), name="test_addr", **data))
        a_inside, b_inside = Signal(name="read_inside", **data), Signal(name="test_inside", **data)
        # the depth read, registered (the block RAM's output is slow)
        old = Signal(SCREEN_DEPTH.shape, name="read_depth", **data)
        # the writes of the two slots ahead of a fragment, which its read
        # missed (a command is taken with both stages empty, so after one
        # these are empty slots)
        fw = [Signal(StructLayout({"valid": 1, "addr": range(size), "z": SCREEN_DEPTH.shape}),
                     name=f"written{k}") for k in (1, 2)]
        b_same = [Signal(name=f"test_same{k}", **data) for k in (1, 2)]

        with m.If(adv):
            m.d.sync += [a_valid.eq(take), a.eq(frag), a_addr.eq(frag.y * cfg.width + frag.x),
                         a_inside.eq((frag.x < cfg.width) & (frag.y < cfg.height)),
                         b_valid.eq(a_valid), b.eq(a), b_addr.eq(a_addr), b_inside.eq(a_inside),
                         # the fragment in B now writes next; the last write
                         # becomes the one before
                         b_same[0].eq(a_addr == b_addr), b_same[1].eq(a_addr == fw[0].addr)]
        forward1 = b_same[0] & fw[0].valid
        forward2 = b_same[1] & fw[1].valid
        # the three depths the fragment may meet compared side by side, the
        # comparison chosen after them: the choice of a depth before one
        # comparator lengthened the path into the buffers' write enables
        nearer = Mux(forward1, b.z < fw[0].z, Mux(forward2, b.z < fw[1].z, b.z < old))
        passed = b_valid & b_inside & nearer
        write = adv & passed
        out = payload_register(m, self.o.payload, name="out")
        with m.If(adv):
            m.d.sync += [self.o.valid.eq(b_valid), out.x.eq(b.x), out.y.eq(b.y), out.z.eq(b.z),
                         out.rgb.eq(b.rgb), out.passed.eq(passed),
                         fw[0].valid.eq(passed), fw[0].addr.eq(b_addr), fw[0].z.eq(b.z),
                         fw[1].eq(fw[0])]
        # the counter takes a write a cycle late, from a register: on the
        # write enable's net its carry chain drew that net across the chip
        count = Signal(cfg.count_width, name="count")
        wrote = Signal(name="wrote")
        m.d.sync += wrote.eq(write)
        m.d.comb += self.written.eq(count)
        with m.If(wrote):
            m.d.sync += count.eq(count + 1)

        # -- commands --------------------------------------------------------
        f_adv = can_take(self.frame)
        r_valid, f_valid = Signal(name="frame_read_valid"), Signal(name="frame_valid")
        r_xy, f_xy = (Signal(xy_layout, name="frame_read_xy", **data),
                      Signal(xy_layout, name="frame_xy", **data))
        rgb = Signal(24, name="frame_rgb", **data)
        m.d.comb += [self.frame.valid.eq(f_valid), self.frame.payload.x.eq(f_xy.x),
                     self.frame.payload.y.eq(f_xy.y), self.frame.payload.z.eq(old),
                     self.frame.payload.rgb.as_value().eq(rgb),
                     self.busy.eq(mode != _Mode.RUN)]
        m.d.comb += self.cmd.ready.eq((mode == _Mode.RUN) & ~a_valid & ~b_valid)

        def step_address():
            wrap = cx == cfg.width - 1
            m.d.sync += [addr.eq(addr + 1), cx.eq(Mux(wrap, 0, cx + 1)), cy.eq(cy + wrap)]

        # (if/elif rather than a switch, whose Verilog is a case statement
        # without a default that Verilator's CASEINCOMPLETE flags)
        with m.If(mode == _Mode.RUN):
            m.d.comb += [depth_r.addr.eq(frag.y * cfg.width + frag.x), depth_r.en.eq(adv),
                         depth_w.addr.eq(b_addr), depth_w.data.eq(b.z), depth_w.en.eq(write),
                         colour_w.addr.eq(b_addr), colour_w.data.eq(b.rgb.as_value()),
                         colour_w.en.eq(write)]
            with m.If(adv):
                m.d.sync += old.eq(depth_r.data)
            with m.If(self.cmd.valid & self.cmd.ready):
                m.d.sync += [addr.eq(0), cx.eq(0), cy.eq(0)]
                with m.If(self.cmd.payload == DepthCommand.CLEAR):
                    m.d.sync += [mode.eq(_Mode.CLEAR), count.eq(0)]
                with m.Else():
                    m.d.sync += mode.eq(_Mode.READ_OUT)
        with m.Elif(mode == _Mode.CLEAR):
            m.d.comb += [depth_w.addr.eq(addr), depth_w.data.eq(cfg.clear_depth),
                         depth_w.en.eq(1), colour_w.addr.eq(addr),
                         colour_w.data.eq(cfg.clear_rgb), colour_w.en.eq(1)]
            step_address()
            with m.If(addr == size - 1):
                m.d.sync += mode.eq(_Mode.RUN)
        with m.Else():              # READ_OUT: address, read, frame register
            m.d.comb += [depth_r.addr.eq(addr), depth_r.en.eq(f_adv),
                         colour_r.addr.eq(addr), colour_r.en.eq(f_adv)]
            with m.If(f_adv):
                m.d.sync += [f_valid.eq(r_valid), f_xy.eq(r_xy), old.eq(depth_r.data),
                             rgb.eq(colour_r.data)]
                with m.If(addr < size):
                    m.d.sync += [r_valid.eq(1), r_xy.x.eq(cx), r_xy.y.eq(cy)]
                    step_address()
                with m.Else():
                    m.d.sync += r_valid.eq(0)
                    with m.If(~r_valid):
                        m.d.sync += mode.eq(_Mode.RUN)
        return m
