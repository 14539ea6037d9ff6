"""Model of :mod:`hshade.hdl.depth`: the less-than depth test and the
buffers: the result of testing fragment by fragment, computed on arrays."""

from dataclasses import dataclass, field

import numpy as np

from ..formats import DepthConfig, INTENSITY, SCREEN_DEPTH


__all__ = ["DepthBuffers", "depth_test", "depth_test_arrays", "frame_payloads"]


@dataclass
class DepthBuffers:
    """The buffers of a :class:`~hshade.hdl.depth.DepthUnit`: ``depth``
    (height, width) and ``rgb`` (height, width, 3), and the ``written``
    counter. A new one is cleared."""
    cfg: DepthConfig = field(default_factory=DepthConfig)
    depth: np.ndarray = None
    rgb: np.ndarray = None
    written: int = 0

    def __post_init__(self):
        if self.depth is None:
            self.clear()

    def clear(self):
        c = self.cfg
        self.depth = np.full((c.height, c.width), c.clear_depth, np.int64)
        colour = [(c.clear_rgb >> (8 * k)) & 0xFF for k in range(3)]
        self.rgb = np.tile(np.array(colour, np.int64), (c.height, c.width, 1))
        self.written = 0


_RGB_ITEM = np.dtype((np.void, 3 * np.dtype(np.int64).itemsize))


def _in_range(f, cfg):
    """Whether one fragment's fields are in their ranges (the input port's)."""
    x, y, z = int(f["x"]), int(f["y"]), int(f["z"])
    return (0 <= x < 1 << cfg.x_width and 0 <= y < 1 << cfg.y_width
            and SCREEN_DEPTH.raw_min <= z <= SCREEN_DEPTH.raw_max
            and all(INTENSITY.raw_min <= int(c) <= INTENSITY.raw_max for c in f["rgb"]))


def depth_test_arrays(x, y, z, rgb, buffers):
    """:func:`depth_test` on arrays: ``x``, ``y``, ``z`` (n,) and ``rgb``
    (n, 3) integers in stream order, already in their fields' ranges.
    Writes ``buffers``; returns ``passed`` (n,) bool.

    At one pixel the buffer after k fragments is min(initial, z_1..z_k), so
    fragment k passes iff z_k < min(initial, z_1..z_(k-1)). The fragments
    are sorted by pixel (stably, so each pixel's run stays in stream order)
    and one ``minimum.accumulate`` gives the running minimum of every run:
    each run is offset below all the runs before it, so it restarts there.
    The colour left at a pixel is its last passing fragment's. Only the
    fragments that share a pixel are sorted; one alone at its pixel (most,
    in a closed mesh with its back faces culled) is tested against the
    buffer as it is.
    """
    cfg = buffers.cfg
    x, y, z = (np.asarray(a, np.int64).reshape(-1) for a in (x, y, z))
    rgb = np.asarray(rgb, np.int64).reshape(-1, 3)
    passed = np.zeros(len(z), bool)
    if len(z) == 0:
        return passed
    if x.max() < cfg.width and y.max() < cfg.height:
        # all in the buffer (the rasterizer's fragments are): no selection
        inside, pixel = None, y * cfg.width + x
    else:
        inside = np.flatnonzero((x < cfg.width) & (y < cfg.height))
        if len(inside) == 0:
            return passed
        pixel = y[inside] * cfg.width + x[inside]
    buffers.depth = np.ascontiguousarray(buffers.depth)
    buffers.rgb = np.ascontiguousarray(buffers.rgb)
    frag = np.arange(len(z)) if inside is None else inside
    # a fragment alone at its pixel meets the buffer as it is; the ones that
    # share a pixel are tested in runs
    ok = z[frag] < buffers.depth.reshape(-1)[pixel]
    write = ok.copy()
    shared = np.flatnonzero(np.bincount(pixel)[pixel] > 1)
    if len(shared):
        order = shared[np.argsort(pixel[shared], kind="stable")]
        ok[order], write[order] = _runs_test(pixel[order], z[frag[order]], buffers)
    passed[frag] = ok
    _write_winners(buffers, pixel, frag, z, rgb, write)
    buffers.written = (buffers.written + int(ok.sum())) % (1 << cfg.count_width)
    return passed


def _runs_test(pixel, zs, buffers):
    """The test of fragments sorted by ``pixel`` (each pixel's run in stream
    order) with depths ``zs``: whether each passes, and which pass last in
    their run (the ones whose depth and colour stay in the buffer)."""
    first = np.ones(len(pixel), bool)    # the first fragment of a pixel's run
    first[1:] = pixel[1:] != pixel[:-1]
    run = np.cumsum(first) - 1
    offset = (run[-1] - run) * (SCREEN_DEPTH.raw_max - SCREEN_DEPTH.raw_min + 1)
    running = np.minimum.accumulate(zs - SCREEN_DEPTH.raw_min + offset) - offset \
        + SCREEN_DEPTH.raw_min           # min(z_1..z_k) within the run
    before = buffers.depth.reshape(-1)[pixel]    # the buffer as each fragment meets it
    before[~first] = np.minimum(before[~first], running[np.flatnonzero(~first) - 1])
    ok = zs < before
    # a passing fragment is its run's minimum so far: the last one of a run
    # leaves both its depth and its colour
    win = np.flatnonzero(ok)
    last = np.zeros(len(ok), bool)
    if len(win):
        last[win[np.r_[pixel[win][1:] != pixel[win][:-1], True]]] = True
    return ok, last


def _write_winners(buffers, pixel, frag, z, rgb, write):
    """Fragments ``frag`` (at ``pixel``) where ``write`` is set leave their
    depth and colour in the buffers."""
    win = np.flatnonzero(write)
    if len(win) == 0:
        return
    buffers.depth.reshape(-1)[pixel[win]] = z[frag[win]]
    # a colour moved as one 24-byte item: NumPy's row-wise fancy assignment
    # is several times slower
    buffers.rgb.reshape(-1, 3).view(_RGB_ITEM)[pixel[win], 0] = \
        np.ascontiguousarray(rgb).view(_RGB_ITEM)[frag[win], 0]


def depth_test(fragments, buffers):
    """Test and write ``fragments`` (dicts x, y, z, rgb[3]) in order into
    ``buffers``; returns the unit's output stream: each fragment with
    ``passed``. A fragment outside the buffer never passes. A fragment
    outside its fields' ranges raises ``ValueError``, the fragments before
    it written."""
    cfg = buffers.cfg
    fragments = list(fragments)
    n = len(fragments)
    try:
        x = np.array([f["x"] for f in fragments], np.int64)
        y = np.array([f["y"] for f in fragments], np.int64)
        z = np.array([f["z"] for f in fragments], np.int64)
        rgb = np.array([f["rgb"] for f in fragments], np.int64).reshape(n, 3)
    except (OverflowError, ValueError, TypeError):
        bad = next((k for k, f in enumerate(fragments) if not _in_range(f, cfg)), None)
        if bad is None:
            raise
    else:
        good = ((x >= 0) & (x < 1 << cfg.x_width) & (y >= 0) & (y < 1 << cfg.y_width)
                & (z >= SCREEN_DEPTH.raw_min) & (z <= SCREEN_DEPTH.raw_max)
                & np.all((rgb >= INTENSITY.raw_min) & (rgb <= INTENSITY.raw_max), axis=1))
        bad = None if good.all() else int(np.argmin(good))
    if bad is not None:
        depth_test(fragments[:bad], buffers)
        raise ValueError(f"depth_test: fragment {fragments[bad]} outside its fields' ranges")
    passed = depth_test_arrays(x, y, z, rgb, buffers).astype(int)
    return [{"x": xk, "y": yk, "z": zk, "rgb": ck, "passed": pk}
            for xk, yk, zk, ck, pk in zip(x.tolist(), y.tolist(), z.tolist(), rgb.tolist(),
                                          passed.tolist())]


def frame_payloads(buffers, origin=(0, 0)):
    """The read-out stream of ``buffers``: every pixel in raster order, at
    its frame coordinates (its place in the buffers plus the tile's
    ``origin``)."""
    cfg = buffers.cfg
    ox, oy = origin
    depth = np.asarray(buffers.depth, np.int64).reshape(-1).tolist()
    rgb = np.asarray(buffers.rgb, np.int64).reshape(-1, 3).tolist()
    coords = ((ox + x, oy + y) for y in range(cfg.height) for x in range(cfg.width))
    return [{"x": x, "y": y, "z": z, "rgb": c} for (x, y), z, c in zip(coords, depth, rgb)]
