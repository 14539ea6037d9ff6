"""Host side: a frame larger than the module's buffers, rendered tile by tile.

The module's depth and colour buffers hold one tile of ``tile_width`` x
``tile_height`` pixels. A CLEAR command carrying a tile's origin (ox, oy)
moves its window to [ox, ox + tile_width) x [oy, oy + tile_height) of the
frame; the triangles that follow keep their frame coordinates, and their
pixels inside the window come out as the whole frame's would (the set-up's
edge functions and planes do not change under the translation, docs/raster.md).
So the host renders a W x H frame as:

- :class:`TileGrid`: the tiles covering the frame, in raster order;
- :func:`bin_triangles`: per tile, the triangles that can cover one of its
  pixels inside the frame, in their order (the depth test keeps the first
  of equal depths, so the order within a tile must be the frame's);
- :func:`tiled_commands`: CONFIG, then per tile CLEAR(origin), its
  triangles, READ_OUT (clearing behind its read);
- :func:`assemble`: the read-outs (frame coordinates) into the frame's
  image and depth, the pixels of edge tiles beyond the frame dropped.

Every triangle sent is a polygon of the module's count since reset, so a
triangle sent to three tiles is three polygons: :func:`sent_triangles`
maps each polygon back to its triangle of the frame.
"""

from dataclasses import dataclass

import numpy as np

from ..formats import MAX_VIEWPORT, OP_CODES
from .scene import MAX_FRAME
from .shader import frame_commands


__all__ = ["TileGrid", "bin_triangles", "sent_triangles", "tiled_commands", "assemble",
           "clear_command", "MAX_FRAME"]


def _check_side(name, value, hi):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an integer, not {value!r}")
    if not 1 <= value <= hi:
        raise ValueError(f"{name} must be from 1 to {hi}, not {value}")


@dataclass(frozen=True)
class TileGrid:
    """The tiles of ``tile_width`` x ``tile_height`` pixels that cover a
    frame of ``width`` x ``height``, in raster order (left to right, then
    top to bottom). The last column and row may reach beyond the frame.

    Parameters are keyword-friendly integers: the frame 1..MAX_FRAME a side,
    a tile 1..MAX_VIEWPORT (the module's buffers)."""
    width: int
    height: int
    tile_width: int = 64
    tile_height: int = 64

    def __post_init__(self):
        _check_side("width", self.width, MAX_FRAME)
        _check_side("height", self.height, MAX_FRAME)
        _check_side("tile_width", self.tile_width, MAX_VIEWPORT)
        _check_side("tile_height", self.tile_height, MAX_VIEWPORT)

    @property
    def columns(self):
        return -(-self.width // self.tile_width)

    @property
    def rows(self):
        return -(-self.height // self.tile_height)

    def __len__(self):
        return self.columns * self.rows

    @property
    def origins(self):
        """Each tile's origin (x, y), the pixel at its top-left, in raster
        order."""
        return [(col * self.tile_width, row * self.tile_height)
                for row in range(self.rows) for col in range(self.columns)]


def _pixel_boxes(xy, grid, one=1):
    """Per triangle, the first and last pixel column and row inside the
    frame whose centre its bounding box holds, vertices in units of
    1 / ``one`` pixel: a pixel's centre is at (x + 0.5, y + 0.5), so the
    columns are ceil(min x / one - 1/2) .. floor(max x / one - 1/2),
    computed on 2 x - one, in half units (min x .. max x - 1 for whole
    pixels, where a centre never lies on the box's edge). Empty (last <
    first) for a triangle with no pixel of the frame."""
    lo = np.maximum(-((one - 2 * xy.min(axis=1)) // (2 * one)), 0)
    hi = np.minimum((2 * xy.max(axis=1) - one) // (2 * one), [grid.width - 1, grid.height - 1])
    return lo, hi


def _edges_reach(xy, tri, x0, y0, x1, y1, one=1):
    """Whether triangle ``tri[k]`` can cover a pixel centre of the
    rectangle of pixels x0..x1, y0..y1 (arrays, one per candidate): no edge
    of it has all four corner centres strictly outside. In doubled
    coordinates (centres at (2x + 1) ``one``, vertices in units of 1 /
    ``one`` pixel) the edge functions are exact integers.
    A centre on an edge counts as reached, whatever the fill rule, and a
    triangle of no area is kept: both only send a triangle that draws
    nothing, never drop one that draws."""
    v = 2 * xy[tri]                                              # (n, 3, 2)
    area = ((v[:, 1, 0] - v[:, 0, 0]) * (v[:, 2, 1] - v[:, 0, 1])
            - (v[:, 1, 1] - v[:, 0, 1]) * (v[:, 2, 0] - v[:, 0, 0]))
    sign = np.sign(area)
    cx = np.stack([2 * x0 + 1, 2 * x1 + 1], axis=1) * one        # (n, 2)
    cy = np.stack([2 * y0 + 1, 2 * y1 + 1], axis=1) * one
    reach = np.ones(len(tri), bool)
    for a, b in ((0, 1), (1, 2), (2, 0)):
        dx = (v[:, b, 0] - v[:, a, 0])[:, None, None]
        dy = (v[:, b, 1] - v[:, a, 1])[:, None, None]
        px = cx[:, None, :] - v[:, a, 0][:, None, None]          # (n, 1, 2): corner x
        py = cy[:, :, None] - v[:, a, 1][:, None, None]          # (n, 2, 1): corner y
        inside = sign[:, None, None] * (dx * py - dy * px)       # (n, 2, 2)
        reach &= inside.reshape(len(tri), 4).max(axis=1) >= 0
    return reach | (area == 0)


def bin_triangles(xy, grid, *, exact=True, subpixel_bits=0):
    """Per tile of ``grid`` (a :class:`TileGrid`, in its order), the
    indices (int64 arrays, ascending) of the triangles of ``xy`` ((T, 3, 2)
    raw screen positions with ``subpixel_bits`` fractional bits) that can
    cover a pixel of the tile inside the frame: their bounding box holds one
    of its pixel centres, and (``exact``) no edge has the tile's pixel
    centres all strictly outside. A triangle with no pixel in the frame is
    in no tile."""
    if not isinstance(grid, TileGrid):
        raise TypeError(f"grid must be a TileGrid, not {grid!r}")
    xy = np.asarray(xy, np.int64).reshape(-1, 3, 2)
    one = 1 << subpixel_bits
    lo, hi = _pixel_boxes(xy, grid, one)
    size = np.array([grid.tile_width, grid.tile_height])
    first, last = lo // size, hi // size                         # tile column, row
    boxed = np.flatnonzero(np.all(hi >= lo, axis=1))
    spans = (last - first + 1)[boxed]
    counts = spans[:, 0] * spans[:, 1]
    # every (triangle, tile) pair of the boxes, triangle by triangle, so
    # that a stable sort by tile keeps each tile's triangles in order
    tri = np.repeat(boxed, counts)
    k = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    across = np.repeat(spans[:, 0], counts)
    col = first[tri, 0] + k % across
    row = first[tri, 1] + k // across
    if exact and len(tri):
        x0 = np.maximum(col * grid.tile_width, lo[tri, 0])
        y0 = np.maximum(row * grid.tile_height, lo[tri, 1])
        x1 = np.minimum((col + 1) * grid.tile_width - 1, hi[tri, 0])
        y1 = np.minimum((row + 1) * grid.tile_height - 1, hi[tri, 1])
        keep = _edges_reach(xy, tri, x0, y0, x1, y1, one)
        tri, col, row = tri[keep], col[keep], row[keep]
    tile = row * grid.columns + col
    order = np.argsort(tile, kind="stable")
    tri, tile = tri[order], tile[order]
    bounds = np.searchsorted(tile, np.arange(len(grid) + 1))
    return [tri[a:b] for a, b in zip(bounds[:-1], bounds[1:])]


def sent_triangles(bins):
    """For each polygon the tiled stream sends, in order, the index of its
    triangle in the frame (int64)."""
    return np.concatenate([np.zeros(0, np.int64), *bins]).astype(np.int64)


def clear_command(origin):
    """A CLEAR command moving the tile window to ``origin`` (x, y)."""
    x, y = origin
    return {"op": OP_CODES["clear"], "body": {"clear": {"x": int(x), "y": int(y)}}}


def tiled_commands(quantized, mode, setup, grid, *, bins=None):
    """The command stream of a frame rendered tile by tile: CONFIG, then
    per tile of ``grid`` CLEAR(its origin), its triangles of ``quantized``
    (a :class:`~.host.QuantizedGeometry`) in their order, READ_OUT with
    ``clear`` set (the buffers cleared behind the read, docs/shader.md).
    ``mode`` is a mode number (or one per triangle); ``bins`` is
    :func:`bin_triangles` of them, when already made. Raises ``ValueError``
    as :func:`~.shader.frame_commands` does for a value outside its
    format."""
    if bins is None:
        bins = bin_triangles(quantized.xy, grid,
                             subpixel_bits=getattr(quantized, "subpixel_bits", 0))
    if len(bins) != len(grid):
        raise ValueError(f"bins has {len(bins)} tiles, the grid {len(grid)}")
    whole = frame_commands(quantized, mode, setup)
    config, triangles = whole[0], whole[1:]
    # the read-out clears the buffers behind it, so the next tile's CLEAR
    # finds them clean and skips its sweep: one sweep of the buffers a tile
    read_out = {"op": OP_CODES["read_out"], "body": {"read_out": {"clear": 1}}}
    commands = [config]
    for origin, indices in zip(grid.origins, bins):
        commands.append(clear_command(origin))
        commands.extend(triangles[i] for i in indices.tolist())
        commands.append(read_out)
    return commands


def _flat_words(frame_words):
    """The read-out words as one list, given flat (an RTL engine's
    ``frames``) or one list per READ_OUT (the model's)."""
    if frame_words and isinstance(frame_words[0], list):
        return [word for frame in frame_words for word in frame]
    return list(frame_words)


def assemble(frame_words, grid):
    """The frame's ``(rgb, depth)``, (height, width, 3) uint8 and (height,
    width) int64, from the read-out words of every tile (dicts ``x``, ``y``,
    ``z``, ``rgb`` at frame coordinates, flat or one list per READ_OUT).
    Words beyond the frame (an edge tile's) are dropped; raises
    ``ValueError`` if a pixel of the frame has none."""
    words = _flat_words(frame_words)
    # one pass over the dicts (a 1920 x 1080 frame reads out 2 M of them)
    fields = np.fromiter((v for w in words for v in (w["x"], w["y"], w["z"], *w["rgb"])),
                         np.int64, 6 * len(words)).reshape(len(words), 6)
    x, y, z, colour = fields[:, 0], fields[:, 1], fields[:, 2], fields[:, 3:]
    inside = (x >= 0) & (x < grid.width) & (y >= 0) & (y < grid.height)
    x, y, z, colour = x[inside], y[inside], z[inside], colour[inside]
    rgb = np.zeros((grid.height, grid.width, 3), np.uint8)
    depth = np.zeros((grid.height, grid.width), np.int64)
    seen = np.zeros((grid.height, grid.width), bool)
    rgb[y, x] = colour
    depth[y, x] = z
    seen[y, x] = True
    if not seen.all():
        my, mx = np.argwhere(~seen)[0]
        raise ValueError(f"the read-out has no word for pixel ({mx}, {my}) of the "
                         f"{grid.width} x {grid.height} frame ({int((~seen).sum())} missing)")
    return rgb, depth
