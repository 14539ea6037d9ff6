"""Depth test and on-chip depth and colour buffers.

A fragment (x, y, z, rgb) is written when its depth is *less than* the
buffer's at its pixel (an equal depth fails: the first fragment drawn at a
depth keeps the pixel). Every fragment comes out again with a ``passed`` flag.
The buffers are ``lib.memory.Memory`` blocks of width x height words, one
read and one write port each (a simple dual-port RAM).

Pipeline (global stall): a fragment's depth is read when it is taken, and
registered in step A (the block RAM's output is slow); in step B it is
compared and, if it passes, written, while the next fragment is read. A
fragment's read misses the writes of the two fragments ahead of it, so
those two writes are kept and forwarded: back-to-back fragments at one
pixel need no stall (docs/raster.md, "Read-after-write").

Commands, taken when no fragment is being tested: *clear* writes the
farthest depth and ``clear_rgb`` to every pixel (width x height cycles) and
zeroes the counter of written fragments; *read out* streams every pixel's
depth and colour on ``frame`` in raster order; *read out and clear* does
both in one sweep, each pixel cleared the cycle after it is read. A clear
of buffers that nothing has written since they were last cleared (at
power-up, by a clear, or behind a read-out) has nothing to write and takes
one cycle: a tile read out and cleared costs the next tile no sweep.
Fragments wait meanwhile.
"""

from types import SimpleNamespace

from amaranth.hdl import Module, Signal, Mux, unsigned
from amaranth.lib import enum, wiring, stream
from amaranth.lib.data import StructLayout, ArrayLayout
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from ..formats import DepthConfig, SCREEN_DEPTH, INTENSITY
from .pipeline import can_take, payload_register


__all__ = ["DepthCommand", "depth_in_layout", "depth_out_layout", "frame_layout", "DepthUnit"]


class DepthCommand(enum.Enum, shape=2):
    CLEAR = 0
    READ_OUT = 1
    READ_OUT_CLEAR = 2      # read out, and clear behind the read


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


def _xy_layout(cfg):
    """A pixel's coordinates, as the read-out carries them to ``frame``."""
    return StructLayout({"x": unsigned(cfg.x_width), "y": unsigned(cfg.y_width)})


def _write_layout(cfg):
    """A depth write that a later fragment's read missed: whether there
    was one, its address and its depth."""
    return StructLayout({"valid": 1, "addr": range(cfg.size), "z": SCREEN_DEPTH.shape})


#: The fragments' and the read-out's registers are data, without reset
#: (hdl.pipeline.Stage); their valid flags reset.
_DATA = dict(reset_less=True)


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
        ``CLEAR``, ``READ_OUT`` or ``READ_OUT_CLEAR``.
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
        """The buffers, the fragments' steps, the ``written`` counter and
        the read-out's registers, then the mode, which drives the buffers'
        ports. The counter is built before the mode: a clear's zero of
        ``count``, the later assignment, then wins when a command is taken
        on the cycle the last fragment's write is counted."""
        m = Module()
        cfg = self.cfg
        bufs = _buffers(m, cfg)
        ctl = _command_state(cfg)
        st = _fragment_steps(m, cfg, self.i, self.o, self.cmd, ctl.mode)
        write = _depth_test(m, st, self.o)
        count = _written_counter(m, cfg, write, self.written)
        fr = _frame_registers(m, cfg, self.frame, st.old)

        mode = ctl.mode
        m.d.comb += [self.busy.eq(mode != _Mode.RUN),
                     self.cmd.ready.eq((mode == _Mode.RUN) & ~st.a_valid & ~st.b_valid)]
        # (if/elif rather than a switch, whose Verilog is a case statement
        # without a default that Verilator's CASEINCOMPLETE flags)
        with m.If(mode == _Mode.RUN):
            _fragment_ports(m, cfg, bufs, st, write, ctl)
            _take_command(m, self.cmd, ctl, count)
        with m.Elif(mode == _Mode.CLEAR):
            _clear_sweep(m, cfg, ctl, bufs)
        with m.Else():
            _read_out(m, cfg, ctl, bufs, fr, st.old)
        return m


def _buffers(m, cfg):
    """The depth buffer (``zbuf``) and the colour buffer (``cbuf``), each with
    one write and one read port, initialised as a clear leaves them."""
    size = cfg.size
    m.submodules.zbuf = depth_mem = Memory(shape=SCREEN_DEPTH.shape, depth=size,
                                           init=[cfg.clear_depth] * size)
    m.submodules.cbuf = colour_mem = Memory(shape=24, depth=size, init=[cfg.clear_rgb] * size)
    # each port takes its signals' names from the variable it is bound to
    depth_w = depth_mem.write_port()
    depth_r = depth_mem.read_port()
    colour_w = colour_mem.write_port()
    colour_r = colour_mem.read_port()
    return SimpleNamespace(depth_w=depth_w, depth_r=depth_r, colour_w=colour_w,
                           colour_r=colour_r)


def _command_state(cfg):
    """The mode, and the address of a clear or read-out with its pixel's x
    and y. The address runs to ``size``: a read-out steps past its last
    pixel and waits there for its last reads to leave. ``clean``: no pixel
    written since the buffers were last cleared; it describes the memories,
    which start cleared and keep their contents through a reset, so it
    starts set and a reset leaves it as it is (a sweep cut short by a
    reset never set it). ``wipe``: the read-out clears behind it, at
    ``wipe_addr`` when ``wipe_pending``."""
    return SimpleNamespace(mode=Signal(_Mode, name="mode"),
                           clean=Signal(init=1, name="clean", reset_less=True),
                           wipe=Signal(name="wipe"),
                           wipe_pending=Signal(name="wipe_pending"),
                           wipe_addr=Signal(range(cfg.size), name="wipe_addr", **_DATA),
                           addr=Signal(range(cfg.size + 1), name="cmd_addr"),
                           x=Signal(range(cfg.width), name="cmd_x"),
                           y=Signal(range(cfg.height), name="cmd_y"))


def _pixel_address(cfg, p):
    """The buffer address of ``p``'s pixel (x, y), in raster order."""
    return p.y * cfg.width + p.x


def _fragment_steps(m, cfg, i, o, cmd, mode):
    """Steps A (the depth read) and B (compare, write) of the fragments on
    ``i``, and the two writes ahead of the fragment in B.

    Fragments are taken in RUN mode only, and not while a command waits: a
    command is taken with both steps empty, which a steady stream of
    fragments would never leave them."""
    adv = can_take(o)
    frag = i.payload
    take = i.valid & i.ready
    m.d.comb += i.ready.eq(adv & (mode == _Mode.RUN) & ~cmd.valid)
    a_valid, b_valid = Signal(name="read_valid"), Signal(name="test_valid")
    a, b = (Signal(depth_in_layout(cfg), name="read_frag", **_DATA),
            Signal(depth_in_layout(cfg), name="test_frag", **_DATA))
    a_addr, b_addr = (Signal(range(cfg.size), name="read_addr", **_DATA),
                      Signal(range(cfg.size), name="test_addr", **_DATA))
    a_inside, b_inside = Signal(name="read_inside", **_DATA), Signal(name="test_inside", **_DATA)
    # the depth read, registered (the block RAM's output is slow)
    old = Signal(SCREEN_DEPTH.shape, name="read_depth", **_DATA)
    # the writes of the two slots ahead of a fragment, which its read
    # missed (a command is taken with both stages empty, so after one
    # these are empty slots)
    fw = [Signal(_write_layout(cfg), name=f"written{k}") for k in (1, 2)]
    b_same = [Signal(name=f"test_same{k}", **_DATA) for k in (1, 2)]

    with m.If(adv):
        m.d.sync += [a_valid.eq(take), a.eq(frag), a_addr.eq(_pixel_address(cfg, frag)),
                     a_inside.eq((frag.x < cfg.width) & (frag.y < cfg.height)),
                     b_valid.eq(a_valid), b.eq(a), b_addr.eq(a_addr), b_inside.eq(a_inside),
                     # the fragment in B now writes next; the last write
                     # becomes the one before
                     b_same[0].eq(a_addr == b_addr), b_same[1].eq(a_addr == fw[0].addr)]
    return SimpleNamespace(adv=adv, frag=frag, a_valid=a_valid, b_valid=b_valid, b=b,
                           b_addr=b_addr, b_inside=b_inside, b_same=b_same, old=old, fw=fw)


def _depth_test(m, st, o):
    """Step B's less-than test and the output register on ``o``, which
    also records the test's write as the next fragment's first forwarded
    one. Returns the buffers' write enable."""
    b, fw = st.b, st.fw
    forward1 = st.b_same[0] & fw[0].valid
    forward2 = st.b_same[1] & fw[1].valid
    # the three depths the fragment may meet compared side by side, the
    # comparison chosen after them: the choice of a depth before one
    # comparator lengthened the path into the buffers' write enables
    nearer = Mux(forward1, b.z < fw[0].z, Mux(forward2, b.z < fw[1].z, b.z < st.old))
    passed = st.b_valid & st.b_inside & nearer
    write = st.adv & passed
    out = payload_register(m, o.payload, name="out")
    with m.If(st.adv):
        m.d.sync += [o.valid.eq(st.b_valid), out.x.eq(b.x), out.y.eq(b.y), out.z.eq(b.z),
                     out.rgb.eq(b.rgb), out.passed.eq(passed),
                     fw[0].valid.eq(passed), fw[0].addr.eq(st.b_addr), fw[0].z.eq(b.z),
                     fw[1].eq(fw[0])]
    return write


def _written_counter(m, cfg, write, written):
    """The counter of fragments written, on ``written``. Returns its
    register, which a clear zeroes."""
    # the counter takes a write a cycle late, from a register: on the
    # write enable's net its carry chain drew that net across the chip
    count = Signal(cfg.count_width, name="count")
    wrote = Signal(name="wrote")
    m.d.sync += wrote.eq(write)
    m.d.comb += written.eq(count)
    with m.If(wrote):
        m.d.sync += count.eq(count + 1)
    return count


def _frame_registers(m, cfg, frame, old):
    """The read-out's registers: a pixel's coordinates while its buffers
    are read (``frame_read_*``), and the output register on ``frame``. Its
    depth is ``old``, the fragments' registered depth read, which a
    read-out reuses: no fragment is in flight while one runs."""
    f_adv = can_take(frame)
    r_valid, f_valid = Signal(name="frame_read_valid"), Signal(name="frame_valid")
    xy = _xy_layout(cfg)
    r_xy, f_xy = (Signal(xy, name="frame_read_xy", **_DATA),
                  Signal(xy, name="frame_xy", **_DATA))
    rgb = Signal(24, name="frame_rgb", **_DATA)
    m.d.comb += [frame.valid.eq(f_valid), frame.payload.x.eq(f_xy.x),
                 frame.payload.y.eq(f_xy.y), frame.payload.z.eq(old),
                 frame.payload.rgb.as_value().eq(rgb)]
    return SimpleNamespace(adv=f_adv, r_valid=r_valid, f_valid=f_valid, r_xy=r_xy, f_xy=f_xy,
                           rgb=rgb)


def _fragment_ports(m, cfg, bufs, st, write, ctl):
    """RUN mode's ports: the depth read of the fragment being taken, its
    data registered for step B, and step B's writes of a passing
    fragment's depth and colour (after which the buffers are not clean)."""
    m.d.comb += [bufs.depth_r.addr.eq(_pixel_address(cfg, st.frag)), bufs.depth_r.en.eq(st.adv),
                 bufs.depth_w.addr.eq(st.b_addr), bufs.depth_w.data.eq(st.b.z),
                 bufs.depth_w.en.eq(write),
                 bufs.colour_w.addr.eq(st.b_addr), bufs.colour_w.data.eq(st.b.rgb.as_value()),
                 bufs.colour_w.en.eq(write)]
    with m.If(st.adv):
        m.d.sync += st.old.eq(bufs.depth_r.data)
    with m.If(write):
        m.d.sync += ctl.clean.eq(0)


def _take_command(m, cmd, ctl, count):
    """In RUN mode, a command taken starts its sweep at pixel 0 (a clear
    of clean buffers has none); a clear and a read-out that clears also
    zero the ``written`` counter."""
    with m.If(cmd.valid & cmd.ready):
        m.d.sync += [ctl.addr.eq(0), ctl.x.eq(0), ctl.y.eq(0)]
        with m.If(cmd.payload == DepthCommand.CLEAR):
            m.d.sync += count.eq(0)
            with m.If(~ctl.clean):
                m.d.sync += ctl.mode.eq(_Mode.CLEAR)
        with m.Else():
            wipe = cmd.payload == DepthCommand.READ_OUT_CLEAR
            m.d.sync += [ctl.mode.eq(_Mode.READ_OUT), ctl.wipe.eq(wipe)]
            with m.If(wipe):
                m.d.sync += count.eq(0)


def _step_address(m, cfg, ctl):
    """The sweep's next pixel, in raster order."""
    wrap = ctl.x == cfg.width - 1
    m.d.sync += [ctl.addr.eq(ctl.addr + 1), ctl.x.eq(Mux(wrap, 0, ctl.x + 1)),
                 ctl.y.eq(ctl.y + wrap)]


def _clear_sweep(m, cfg, ctl, bufs):
    """CLEAR mode: one pixel of each buffer written per cycle, then back
    to RUN after the last."""
    m.d.comb += [bufs.depth_w.addr.eq(ctl.addr), bufs.depth_w.data.eq(cfg.clear_depth),
                 bufs.depth_w.en.eq(1), bufs.colour_w.addr.eq(ctl.addr),
                 bufs.colour_w.data.eq(cfg.clear_rgb), bufs.colour_w.en.eq(1)]
    _step_address(m, cfg, ctl)
    with m.If(ctl.addr == cfg.size - 1):
        m.d.sync += [ctl.mode.eq(_Mode.RUN), ctl.clean.eq(1)]


def _read_out(m, cfg, ctl, bufs, fr, old):
    """READ_OUT mode, under ``frame``'s stall: the address, the buffers'
    read (its pixel's coordinates in the ``frame_read_*`` registers), and
    the output register. Back to RUN as the last pixel leaves ``frame``.
    With ``wipe``, each pixel read is cleared on the next cycle, when the
    read has moved on (a write and a read of one address on the two ports
    of a block RAM in one cycle may read either value)."""
    m.d.comb += [bufs.depth_r.addr.eq(ctl.addr), bufs.depth_r.en.eq(fr.adv),
                 bufs.colour_r.addr.eq(ctl.addr), bufs.colour_r.en.eq(fr.adv),
                 bufs.depth_w.addr.eq(ctl.wipe_addr), bufs.depth_w.data.eq(cfg.clear_depth),
                 bufs.depth_w.en.eq(ctl.wipe_pending),
                 bufs.colour_w.addr.eq(ctl.wipe_addr), bufs.colour_w.data.eq(cfg.clear_rgb),
                 bufs.colour_w.en.eq(ctl.wipe_pending)]
    m.d.sync += [ctl.wipe_pending.eq(ctl.wipe & fr.adv & (ctl.addr < cfg.size)),
                 ctl.wipe_addr.eq(ctl.addr)]
    with m.If(fr.adv):
        m.d.sync += [fr.f_valid.eq(fr.r_valid), fr.f_xy.eq(fr.r_xy), old.eq(bufs.depth_r.data),
                     fr.rgb.eq(bufs.colour_r.data)]
        with m.If(ctl.addr < cfg.size):
            m.d.sync += [fr.r_valid.eq(1), fr.r_xy.x.eq(ctl.x), fr.r_xy.y.eq(ctl.y)]
            _step_address(m, cfg, ctl)
        with m.Else():
            m.d.sync += fr.r_valid.eq(0)
            with m.If(~fr.r_valid):
                m.d.sync += ctl.mode.eq(_Mode.RUN)
                with m.If(ctl.wipe):
                    m.d.sync += ctl.clean.eq(1)
