"""Model of :mod:`hshade.hdl.depth`: the less-than depth test and the
buffers, fragment by fragment."""

from dataclasses import dataclass, field

import numpy as np

from ..formats import DepthConfig, INTENSITY, SCREEN_DEPTH


__all__ = ["DepthBuffers", "depth_test", "frame_payloads"]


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


def depth_test(fragments, buffers):
    """Test and write ``fragments`` (dicts x, y, z, rgb[3]) in order into
    ``buffers``; returns the unit's output stream: each fragment with
    ``passed``. A fragment outside the buffer never passes."""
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


def frame_payloads(buffers):
    """The read-out stream of ``buffers``: every pixel in raster order."""
    cfg = buffers.cfg
    return [{"x": x, "y": y, "z": int(buffers.depth[y, x]),
             "rgb": [int(c) for c in buffers.rgb[y, x]]}
            for y in range(cfg.height) for x in range(cfg.width)]
