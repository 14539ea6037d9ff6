"""Guard-band clipping: screen-space triangles cut to what the vertex
formats can hold.

The hardware takes vertex positions in
:func:`~hshade.formats.screen_format` (-2048..2048 - 2^-S pixels, with S
subpixel bits; whole pixels, -2048..2047, with none) and depths in
:data:`~hshade.formats.SCREEN_DEPTH` (0 nearest, 16 bits). The viewport is
at most 1024 pixels wide, so x and y have a guard band of at least 1024
pixels on each side: a triangle reaching beyond it is cut at the edges of the
coordinate range, where the cut is never seen. Depth has no guard band: the
near plane (depth 0) and the far plane cut through the image.

Each triangle is clipped Sutherland–Hodgman against the six planes of a
:class:`ClipBox`, all triangles at once (polygons of up to nine vertices in
fixed-size arrays with a vertex count each); each clipped polygon is fanned
into triangles. Triangles entirely inside are passed through untouched and in
their place in the order, so a scene that fits gives the same triangles, bit
for bit.
"""

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..formats import SCREEN_DEPTH, screen_format


__all__ = ["ClipBox", "FORMAT_BOX", "format_box", "clip_geometry"]


@dataclass(frozen=True)
class ClipBox:
    """The region kept: ``lo[a] <= v[a] <= hi[a]`` for the coordinates
    a = x, y, depth of every point."""
    lo: tuple
    hi: tuple

    def planes(self):
        """``(axis, bound, keep_above)`` of each plane, x, y, then depth."""
        for axis in range(3):
            yield axis, float(self.lo[axis]), True
            yield axis, float(self.hi[axis]), False

    def contains(self, points):
        """Whether each point (..., 3) lies in the box, boundary included."""
        return np.all((points >= self.lo) & (points <= self.hi), axis=-1)


def format_box(subpixel_bits=0):
    """The box that the host's rounding, floor(v 2^S + 1/2) / 2^S with S =
    ``subpixel_bits``, takes into the vertex formats.

    x and y stop at the format's own limits, raw_min / 2^S and raw_max /
    2^S, half a unit (2^-S / 2 pixels) inside the limits of that rounding:
    a vertex made on one plane has the plane's coordinate exactly, but its
    other coordinate is a float blend of two in-range values and may
    overshoot by an ulp, which at a limit of exactly (k + 1/2) 2^-S would
    round out of range. The half unit is never seen (the planes are 1024
    pixels outside the largest viewport). Depth needs no margin:
    SCREEN_DEPTH's rounding saturates, so an ulp beyond 0 or the far plane
    still gives 0 or the largest depth; and the far plane is the largest
    depth the format holds, raw_max / one."""
    screen = screen_format(subpixel_bits)
    lo, hi = screen.raw_min / screen.one, screen.raw_max / screen.one
    return ClipBox(lo=(lo, lo, 0.0), hi=(hi, hi, SCREEN_DEPTH.raw_max / SCREEN_DEPTH.one))


#: The box of whole-pixel positions (:func:`format_box` with no subpixel
#: bits): -2048..2047 pixels.
FORMAT_BOX = format_box(0)

# Columns of a polygon vertex while it is clipped: the three clipped
# coordinates (x, y, depth), the interpolated vertex normal, and a flag set
# on the vertices the clipper made.
_XY = slice(0, 2)
_DEPTH = 2
_NORMAL = slice(3, 6)
_MADE = 6


def _clip_plane(verts, count, axis, bound, keep_above):
    """One Sutherland–Hodgman pass over convex polygons ``verts`` (N, K, C),
    ``count`` (N,) vertices each, against the half-space
    ``verts[..., axis] >= bound`` (``keep_above``) or ``<= bound``. Returns
    the polygons (N, K + 1, C) and their counts."""
    n, k, c = verts.shape
    dist = (verts[..., axis] - bound) * (1.0 if keep_above else -1.0)     # >= 0: inside
    index = np.arange(k)
    valid = index < count[:, None]
    following = (index + 1) % np.maximum(count, 1)[:, None]
    after = np.take_along_axis(verts, following[..., None], axis=1)
    after_dist = np.take_along_axis(dist, following, axis=1)
    kept = valid & (dist >= 0)
    # strictly across: a vertex on the plane is kept as it is, so no crossing
    # is made at it (that would repeat it)
    across = valid & (((dist > 0) & (after_dist < 0)) | ((dist < 0) & (after_dist > 0)))
    t = np.where(across, dist, 0.0) / np.where(across, dist - after_dist, 1.0)
    made = verts + t[..., None] * (after - verts)
    made[..., axis] = bound             # on the plane exactly, not within an ulp
    made[..., _MADE] = 1.0
    # each edge gives its start (if inside), then its crossing (if any)
    candidates = np.stack([verts, made], axis=2).reshape(n, 2 * k, c)
    emitted = np.stack([kept, across], axis=2).reshape(n, 2 * k)
    slot = np.cumsum(emitted, axis=1) - 1
    rows, cols = np.nonzero(emitted)
    out = np.zeros((n, k + 1, c))
    out[rows, slot[rows, cols]] = candidates[rows, cols]
    return out, emitted.sum(axis=1)


def _fan(verts, count):
    """The triangles (0, j, j + 1) of each convex polygon, polygon by
    polygon: (P, 3, C), and the polygon each came from."""
    j = np.arange(1, verts.shape[1] - 1)
    poly, j = np.nonzero(j[None, :] + 1 < count[:, None])
    j = j + 1
    return np.stack([verts[poly, 0], verts[poly, j], verts[poly, j + 1]], axis=1), poly


def _doubled_area(xy):
    a, b, c = xy[:, 0], xy[:, 1], xy[:, 2]
    return (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])


def _unit(v):
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, norm, out=np.zeros_like(v), where=norm > 0)


def _clip_pieces(geometry, which, box):
    """The triangles ``which`` of ``geometry`` clipped to ``box``: the
    pieces' vertices (P, 3, C) and the triangle each piece came from."""
    coords = np.concatenate([geometry.xy[which], geometry.depth[which][..., None]], axis=-1)
    verts = np.concatenate([coords, geometry.normals[which],
                            np.zeros(coords.shape[:2] + (1,))], axis=-1)
    count = np.full(len(which), 3)
    for axis, bound, keep_above in box.planes():
        verts, count = _clip_plane(verts, count, axis, bound, keep_above)
    pieces, poly = _fan(verts, count)
    # a fan over repeated points has zero area and covers nothing
    keep = _doubled_area(pieces[..., _XY]) != 0
    return pieces[keep], which[poly[keep]]


def clip_geometry(geometry, box=FORMAT_BOX):
    """Clip the triangles of ``geometry`` (a :class:`~hshade.model.host.Geometry`)
    to ``box``; returns the clipped geometry and, per triangle of it, the
    index of the triangle it came from.

    A triangle inside the box (boundary included) is kept as it is. Of one
    that crosses a plane, every vertex inside is kept as it is, and a new one
    is made where an edge crosses the plane: its position and depth are
    interpolated linearly along the edge (exact for the triangle's plane:
    projection is orthographic, so depth is linear in screen space), its
    normal is the linear blend of the vertex normals there, renormalized (see
    below). The pieces keep the triangle's orientation and face normal, and
    come in the triangle's place in the order. A triangle entirely outside
    leaves nothing, and so does a piece of zero area.

    Why renormalize the new vertices' normals: a vertex normal must be a unit
    vector (:class:`~hshade.model.host.Geometry`), because the vertex stage
    lights it as given for Gouraud and the H-test, and so does the ideal
    renderer. The linear blend of two unit normals is shorter, by
    cos(angle / 2), and would darken the new vertex and bias its H-test; the
    unit normal in its direction is the normal Phong shading gives that point,
    so a Gouraud piece interpolates between correct samples. Phong pixels
    normalize the interpolated normal anyway (only its direction counts
    there), and a piece's interior differs from the whole triangle's
    interpolation only in how the directions are weighted, a second-order
    difference.
    """
    coords = np.concatenate([geometry.xy, geometry.depth[..., None]], axis=-1)
    inside = box.contains(coords).all(axis=1)
    pieces, came_from = _clip_pieces(geometry, np.flatnonzero(~inside), box)
    kept = np.flatnonzero(inside)
    normals = pieces[..., _NORMAL]
    made = pieces[..., _MADE] == 1.0
    normals[made] = _unit(normals[made])
    source = np.concatenate([kept, came_from])
    # a stable sort puts the pieces in their triangle's place, in fan order
    order = np.argsort(source, kind="stable")
    clipped = dataclasses.replace(
        geometry.select(source[order]),
        xy=np.concatenate([geometry.xy[kept], pieces[..., _XY]])[order],
        depth=np.concatenate([geometry.depth[kept], pieces[..., _DEPTH]])[order],
        normals=np.concatenate([geometry.normals[kept], normals])[order])
    return clipped, source[order]
