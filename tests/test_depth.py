"""The depth unit against its model, bit for bit: every fragment's pass
flag, the final depth and colour buffers (read out through the frame port),
the written counter; fragments at one pixel back to back (the read-after-
write hazard); clear; fragments outside the buffer. Random input gaps and
output stalls throughout."""

import numpy as np
import pytest

from amaranth.hdl import Value
from amaranth.sim import Simulator

from hshade.formats import DepthConfig
from hshade.hdl.depth import DepthCommand, DepthUnit
from hshade.model.depth import DepthBuffers, depth_test, frame_payloads
from hshade.model.raster import rasterize
from hshade.model.setup import triangle_payload
from hshade.sim.engines.harness import cosim, pack, receive, send

from raster_cases import check_frame, clear_first, read_out, wait_idle


def check(dut, fragments, *, name, seed=0, gap=0.25, stall=0.25, clear_before=False,
          buffers=None):
    """Run ``fragments`` through ``dut`` and compare its output stream, its
    frame and its counter with the model's."""
    buffers = buffers or DepthBuffers(dut.cfg)
    expected = depth_test(fragments, buffers)
    if clear_before:
        buffers.clear()
    run = cosim(dut, fragments, expected, name=name, seed=seed, gap=gap, stall=stall,
                setup=clear_first(dut),
                finish=read_out(dut, seed=seed + 1, clear_before=clear_before))
    frame, written = run.finish
    check_frame(name, frame_payloads(buffers), frame)
    assert written == buffers.written
    return run, expected


def random_fragments(cfg, n, seed, *, x_bits=None, y_bits=None):
    """Fragments over every x, y of the fields' ranges (so some fall outside
    a buffer whose size is not a power of two), depths from a small set (so
    that equal depths meet), random colours."""
    rng = np.random.default_rng(seed)
    xs = rng.integers(0, 1 << (x_bits or cfg.x_width), n)
    ys = rng.integers(0, 1 << (y_bits or cfg.y_width), n)
    zs = rng.choice([0, 1, 100, 1000, 30000, 65534, 65535], n)
    zs = np.where(rng.random(n) < 0.5, rng.integers(0, 1 << 16, n), zs)
    rgb = rng.integers(0, 256, (n, 3))
    return [{"x": int(x), "y": int(y), "z": int(z), "rgb": [int(c) for c in col]}
            for x, y, z, col in zip(xs, ys, zs, rgb)]


def test_random_fragments_default_size():
    dut = DepthUnit()
    check(dut, random_fragments(dut.cfg, 3000, 1), name="depth_random_64")


def test_random_fragments_outside_and_overdraw():
    """A 13 x 11 buffer: x, y fields reach 15, so a quarter of the
    fragments lie outside and must not be written (nor wrap); each pixel is
    hit about 20 times."""
    dut = DepthUnit(width=13, height=11, clear_rgb=0x123456)
    frags = random_fragments(dut.cfg, 4000, 2)
    assert any(f["x"] >= 13 or f["y"] >= 11 for f in frags)
    _, out = check(dut, frags, name="depth_random_13x11", seed=3)
    assert not any(o["passed"] for f, o in zip(frags, out) if f["x"] >= 13 or f["y"] >= 11)


@pytest.mark.parametrize("order", ["nearer", "farther", "equal", "mixed"])
@pytest.mark.parametrize("stall", [0.0, 0.5])
def test_same_pixel_back_to_back(order, stall):
    """Runs of fragments at one pixel in consecutive cycles: each must see
    the depth the one before it wrote (read-after-write)."""
    dut = DepthUnit(width=8, height=8)
    zs = {"nearer": [900, 800, 700, 600, 500], "farther": [500, 600, 700, 800, 900],
          "equal": [500, 500, 500, 500, 500], "mixed": [500, 700, 400, 400, 450, 100, 65535]}[order]
    frags = []
    for p, (x, y) in enumerate([(3, 4), (3, 4), (0, 0), (7, 7), (3, 4)]):
        for k, z in enumerate(zs):
            frags.append({"x": x, "y": y, "z": z, "rgb": [k, p, z & 0xFF]})
    run, out = check(dut, frags, name=f"depth_b2b_{order}", gap=0.0, stall=stall)
    if stall == 0.0:
        assert run.in_cycles == list(range(run.in_cycles[0], run.in_cycles[0] + len(frags)))
    # by hand: the runs at (0, 0) and (7, 7) and the first at (3, 4) start on
    # a cleared pixel; the second and third at (3, 4) repeat the first's
    # depths, which are then not less than the buffer's, and pass nowhere
    assert sum(o["passed"] for o in out) == {"nearer": 3 * 5, "farther": 3 * 1, "equal": 3 * 1,
                                             "mixed": 3 * 3}[order]


def test_two_overlapping_triangles_back_to_back():
    """The fragments of two overlapping triangles, the second nearer, fed
    pixel by pixel alternately (each pixel of the overlap twice in a row)
    and then one after the other, at full rate."""
    dut = DepthUnit(width=32, height=32)
    far = triangle_payload([(2, 2, 5000), (30, 4, 6000), (8, 29, 7000)], [(200, 10, 10)] * 3)
    near = triangle_payload([(3, 1, 1000), (29, 9, 5500), (6, 30, 2000)], [(10, 200, 10)] * 3)
    from hshade.formats import RasterConfig
    cfg = RasterConfig(width=32, height=32)
    fa, _ = rasterize([far], cfg)
    fb, _ = rasterize([near], cfg)

    def frag(f):
        return {"x": int(f[0]), "y": int(f[1]), "z": int(f[2]), "rgb": [int(c) & 0xFF for c in f[3:6]]}
    by_pixel = {(int(f[0]), int(f[1])): f for f in fb}
    interleaved = []
    for f in fa:
        interleaved.append(frag(f))
        if (int(f[0]), int(f[1])) in by_pixel:
            interleaved.append(frag(by_pixel[(int(f[0]), int(f[1]))]))
    overlap = len(interleaved) - len(fa)
    assert overlap > 100
    run, out = check(dut, interleaved, name="depth_overlap_interleaved", gap=0.0, stall=0.0)
    assert sum(o["passed"] for o in out) == len(interleaved)     # the nearer always wins
    check(DepthUnit(width=32, height=32), [frag(f) for f in fa] + [frag(f) for f in fb],
          name="depth_overlap_sequential", gap=0.0, stall=0.0)


def test_clear_after_drawing():
    """Draw, clear, read out: every pixel cleared, counter zero."""
    dut = DepthUnit(width=16, height=8, clear_rgb=0xABCDEF)
    check(dut, random_fragments(dut.cfg, 500, 4), name="depth_clear", clear_before=True)


def test_latency_and_full_rate():
    dut = DepthUnit(width=16, height=16)
    run, _ = check(dut, random_fragments(dut.cfg, 300, 5), name="depth_rate", gap=0.0, stall=0.0)
    assert set(run.latencies) == {dut.latency}
    assert run.in_cycles == list(range(run.in_cycles[0], run.in_cycles[0] + 300))


def test_config_errors():
    # (on the configuration: a unit whose constructor raises would be
    # reported as an unused elaboratable)
    with pytest.raises(ValueError, match="width must be from 1 to 2048, not 2049"):
        DepthConfig(width=2049)
    with pytest.raises(ValueError, match="clear_rgb must be from 0 to 16777215"):
        DepthConfig(clear_rgb=1 << 24)
    with pytest.raises(TypeError, match="height must be an integer, not 4.0"):
        DepthConfig(height=4.0)


def test_clear_while_a_result_waits():
    """A clear taken while a written fragment's result still waits at the
    output (the pipeline does not move during the clear): the next fragment
    at that pixel sees the cleared depth, not the write from before."""
    dut = DepthUnit(width=8, height=8)
    got = []

    async def bench(ctx):
        ctx.set(dut.o.ready, 0)
        await send(ctx, dut.i, {"x": 1, "y": 1, "z": 5, "rgb": [1, 2, 3]}, name="first")
        for _ in range(4):
            await ctx.tick()
        assert ctx.get(dut.o.valid)                 # waiting, not taken
        await send(ctx, dut.cmd, DepthCommand.CLEAR.value, name="clear")
        for _ in range(dut.cfg.size + 10):
            await ctx.tick()
        assert not ctx.get(dut.busy)
        got.extend(await receive(ctx, dut.o, 1, name="first result"))
        await send(ctx, dut.i, {"x": 1, "y": 1, "z": 100, "rgb": [4, 5, 6]}, name="second")
        got.extend(await receive(ctx, dut.o, 1, name="second result"))

    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.run()
    assert [o["passed"] for o in got] == [1, 1]


# -- the vectorized model against the fragment-by-fragment loop -------------

def reference_depth_test(fragments, buffers):
    """The model as it was first written, one fragment at a time: the
    reference of :func:`depth_test`'s vectorized form."""
    from hshade.formats import INTENSITY, SCREEN_DEPTH
    cfg = buffers.cfg
    out = []
    for f in fragments:
        x, y, z = int(f["x"]), int(f["y"]), int(f["z"])
        if not (0 <= x < 1 << cfg.x_width and 0 <= y < 1 << cfg.y_width
                and SCREEN_DEPTH.raw_min <= z <= SCREEN_DEPTH.raw_max
                and all(INTENSITY.raw_min <= int(c) <= INTENSITY.raw_max for c in f["rgb"])):
            raise ValueError(f"depth_test: fragment {f} outside its fields' ranges")
        passed = x < cfg.width and y < cfg.height and z < buffers.depth[y, x]
        if passed:
            buffers.depth[y, x] = z
            buffers.rgb[y, x] = [int(c) for c in f["rgb"]]
            buffers.written = (buffers.written + 1) % (1 << cfg.count_width)
        out.append({"x": x, "y": y, "z": z, "rgb": [int(c) for c in f["rgb"]],
                    "passed": int(passed)})
    return out


def collision_fragments(cfg, n, seed):
    """Fragments on a few pixels (some outside the buffer), depths from a
    handful of values (equal depths meet all the time), as NumPy integers
    the way the shader model passes them."""
    rng = np.random.default_rng(seed)
    per_pixel = int(rng.choice([2, 10, 40]))
    pixels = rng.integers(0, [1 << cfg.x_width, 1 << cfg.y_width], (max(1, n // per_pixel), 2))
    at = pixels[rng.integers(0, len(pixels), n)]
    zs = np.where(rng.random(n) < 0.7, rng.choice([0, 7, 8, 9, 500, 65534, 65535], n),
                  rng.integers(0, 1 << 16, n))
    rgb = rng.integers(0, 256, (n, 3))
    return [{"x": p[0], "y": p[1], "z": z, "rgb": c} for p, z, c in zip(at, zs, rgb)]


def same_buffers(a, b):
    return (np.array_equal(a.depth, b.depth) and np.array_equal(a.rgb, b.rgb)
            and a.written == b.written)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("size", [(13, 11), (64, 64), (1, 1)])
def test_vectorized_model_equals_the_loop(seed, size):
    cfg = DepthConfig(width=size[0], height=size[1], clear_rgb=0x0A0B0C, count_width=7)
    rng = np.random.default_rng(100 + seed)
    got, want = DepthBuffers(cfg), DepthBuffers(cfg)
    if seed % 2:                         # a drawn buffer, not a cleared one
        got.depth[...] = want.depth[...] = rng.choice([0, 8, 500, 40000, 65535], got.depth.shape)
        got.written = want.written = 120
    for batch in range(3):               # several streams into the same buffers
        frags = collision_fragments(cfg, int(rng.integers(0, 3000)), seed * 10 + batch)
        assert depth_test(frags, got) == reference_depth_test(frags, want)
        assert same_buffers(got, want)


def test_vectorized_model_stops_at_a_bad_fragment():
    cfg = DepthConfig(width=8, height=8)
    frags = collision_fragments(cfg, 400, 7)
    frags[300] = {"x": 3, "y": 3, "z": 1 << 16, "rgb": [1, 2, 3]}
    got, want = DepthBuffers(cfg), DepthBuffers(cfg)
    with pytest.raises(ValueError) as err_got:
        depth_test(frags, got)
    with pytest.raises(ValueError) as err_want:
        reference_depth_test(frags, want)
    assert str(err_got.value) == str(err_want.value)
    assert same_buffers(got, want) and got.written > 0
    assert depth_test([], got) == []


def test_read_out_that_clears():
    """READ_OUT_CLEAR streams the buffers as READ_OUT does and leaves them
    cleared, under random frame stalls; a CLEAR then has nothing to write
    and takes one cycle, while a CLEAR after a write sweeps every pixel."""
    dut = DepthUnit(width=16, height=8, clear_rgb=0x123456)
    fragments = random_fragments(dut.cfg, 300, 5)
    model = DepthBuffers(dut.cfg)
    depth_test(fragments, model)
    first = frame_payloads(model)
    model.clear()
    second_frags = random_fragments(dut.cfg, 200, 6)
    depth_test(second_frags, model)

    async def command_cycles(ctx, command):
        """Cycles from ``command`` taken until the unit is idle again."""
        await send(ctx, dut.cmd, command.value, name=command.name)
        cycles = 0
        while ctx.get(dut.busy):
            await ctx.tick()
            cycles += 1
        return cycles

    async def bench(ctx):
        await send_fragments(ctx, dut, fragments)
        assert await command_cycles(ctx, DepthCommand.CLEAR) == dut.cfg.size  # written: swept
        await send_fragments(ctx, dut, fragments)
        await send(ctx, dut.cmd, DepthCommand.READ_OUT_CLEAR.value, name="read out, clear")
        frame = await receive(ctx, dut.frame, dut.cfg.size, stall=0.4, seed=3, name="frame")
        check_frame("read_out_clear", first, frame)
        await wait_idle(ctx, dut)
        assert ctx.get(dut.written) == 0
        assert await command_cycles(ctx, DepthCommand.CLEAR) == 0         # clean: no sweep
        await send_fragments(ctx, dut, second_frags)
        await send(ctx, dut.cmd, DepthCommand.READ_OUT.value, name="read out")
        frame = await receive(ctx, dut.frame, dut.cfg.size, stall=0.2, seed=4, name="frame")
        check_frame("after_read_out_clear", frame_payloads(model), frame)

    sim = Simulator(dut)
    sim.add_clock(1e-6)
    sim.add_testbench(bench)
    sim.run()


async def send_fragments(ctx, dut, fragments):
    """``fragments`` into ``dut.i`` and their results out of ``dut.o``, then
    wait until the unit is idle."""
    payload = Value.cast(dut.i.payload)
    ctx.set(dut.o.ready, 1)
    for f in fragments:
        ctx.set(payload, pack(dut.i.payload.shape(), f))
        ctx.set(dut.i.valid, 1)
        await ctx.tick().until(dut.i.ready)
    ctx.set(dut.i.valid, 0)
    await wait_idle(ctx, dut)
