"""Host side: mesh -> camera -> viewport -> cull -> clip -> quantized triangles.

Everything here is float64 geometry up to :func:`quantize`, which clips it to
the ranges of the integer formats the hardware takes (:mod:`.clip`) and
rounds it to them: screen positions to S subpixel bits (fixed point, 2^-S
pixel; S = 0 rounds them to whole pixels), depths and normals to their
formats. The fixed-point model and the RTL take the rounded triangles; the
float64 ideal renderer takes the clipped float ones they were rounded from
(:attr:`QuantizedGeometry.geometry`), with either the rounded positions (so
that the three differ only in arithmetic) or the float ones (so that the
rounding of the positions is measured too).

Conventions: view space looks down −z with the viewer at +∞ (orthographic,
as the paper's lighting assumes: L and H are constants per frame); screen x
grows to the right and y downwards, pixel (x, y) has its centre at
(x + 0.5, y + 0.5); depth is 0 at the nearest point of the mesh and grows
away from the viewer (the depth test keeps the smaller).
"""

from dataclasses import dataclass

import numpy as np

from ..formats import MAX_SUBPIXEL_BITS, MODE_NUMBERS, NORMAL, SCREEN_DEPTH, screen_format
from .clip import clip_geometry, format_box


__all__ = ["Camera", "Geometry", "orbit_rotation", "face_and_vertex_normals", "project",
           "cull_back_faces", "quantize", "check_subpixel_bits", "QuantizedGeometry",
           "centroid_normals", "normal_spread", "command_faces"]


@dataclass(frozen=True)
class Camera:
    """An orthographic camera orbiting the mesh's centre.

    ``azimuth`` turns about the vertical axis and ``elevation`` tilts
    towards the viewer, in degrees; ``fill`` is the fraction of the frame's
    shorter side the mesh's bounding sphere spans.
    """
    azimuth: float = 30.0
    elevation: float = 20.0
    fill: float = 0.9


def orbit_rotation(camera):
    az, el = np.radians(camera.azimuth), np.radians(camera.elevation)
    rot_y = np.array([[np.cos(az), 0, np.sin(az)], [0, 1, 0], [-np.sin(az), 0, np.cos(az)]])
    rot_x = np.array([[1, 0, 0], [0, np.cos(el), -np.sin(el)], [0, np.sin(el), np.cos(el)]])
    return rot_x @ rot_y


@dataclass
class Geometry:
    """Screen-space triangles in float64.

    ``xy``: (T, 3, 2) screen coordinates; ``depth``: (T, 3) in [0, 1];
    ``normals``: (T, 3, 3) unit vertex normals in view space; ``face``:
    (T, 3) unit face normals in view space.
    """
    xy: np.ndarray
    depth: np.ndarray
    normals: np.ndarray
    face: np.ndarray

    def __len__(self):
        return len(self.xy)

    def select(self, keep):
        return Geometry(self.xy[keep], self.depth[keep], self.normals[keep], self.face[keep])


def _unit(v):
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, norm, out=np.zeros_like(v), where=norm > 0)


def face_and_vertex_normals(vertices, faces):
    """Unit face normals, and vertex normals as the area-weighted mean of the
    faces around each vertex."""
    tri = vertices[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])   # length = 2 * area
    summed = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(summed, faces[:, k], cross)
    return _unit(cross), _unit(summed)


def project(mesh, camera, size):
    """A trimesh mesh seen by ``camera`` on a frame of ``size``: N for
    N x N pixels, or ``(width, height)``.

    The camera's ``fill`` is a fraction of the frame's shorter side and the
    mesh is centred in the frame, so that it fits a frame of any shape the
    way it fits a square one (a square frame's arithmetic is the same
    either way: its geometry does not depend on how its size is given)."""
    width, height = size if isinstance(size, (tuple, list)) else (size, size)
    rot = orbit_rotation(camera)
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    centre = (vertices.min(axis=0) + vertices.max(axis=0)) / 2
    radius = np.linalg.norm(vertices - centre, axis=1).max()
    view = (vertices - centre) @ rot.T / radius      # inside the unit sphere
    scale = camera.fill * min(width, height) / 2
    x = width / 2 + view[:, 0] * scale
    y = height / 2 - view[:, 1] * scale
    z = (1.0 - view[:, 2]) / 2                                       # 0 nearest
    faces = np.asarray(mesh.faces)
    face, normals = face_and_vertex_normals(vertices @ rot.T, faces)
    xy = np.stack([x, y], axis=-1)[faces]
    return Geometry(xy=xy, depth=z[faces], normals=normals[faces], face=face)


def signed_area(xy):
    """Twice the signed area in screen space; positive for triangles that
    face the viewer (counter-clockwise in view space, clockwise on screen
    with y down)."""
    a, b, c = xy[:, 0], xy[:, 1], xy[:, 2]
    return -((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def cull_back_faces(geometry):
    """Drop triangles that face away from the viewer (or are edge-on)."""
    return geometry.select(signed_area(geometry.xy) > 0)


@dataclass
class QuantizedGeometry:
    """The integer triangles the hardware takes (see :func:`quantize`), and
    the clipped float64 triangles they were rounded from, one for one.

    ``xy`` is raw :func:`~hshade.formats.screen_format` of
    ``subpixel_bits``: pixels times 2^subpixel_bits. ``source`` is, per
    triangle, the index of the scene's triangle it was clipped from
    (clipping may split a triangle into pieces or drop it; ``None``: one
    for one, as for triangles made by hand)."""
    xy: np.ndarray        # (T, 3, 2) int, 2^-subpixel_bits pixel units
    z: np.ndarray         # (T, 3) SCREEN_DEPTH raw
    normals: np.ndarray   # (T, 3, 3) NORMAL raw
    face: np.ndarray      # (T, 3) NORMAL raw
    geometry: Geometry = None
    subpixel_bits: int = 0
    source: np.ndarray = None

    def __len__(self):
        return len(self.xy)

    @property
    def sources(self):
        """:attr:`source`, or each triangle's own index where it is None
        (int64)."""
        if self.source is None:
            return np.arange(len(self), dtype=np.int64)
        return np.asarray(self.source, np.int64)

    @property
    def pixels(self):
        """The rounded positions in pixels (float64, exact: at most 20
        significant bits)."""
        return np.asarray(self.xy, np.float64) / screen_format(self.subpixel_bits).one


def _unit_mean(vectors):
    """The mean of each triangle's three ``vectors`` (T, 3, 3), renormalized."""
    mean = np.asarray(vectors, np.float64).mean(axis=1)
    length = np.linalg.norm(mean, axis=1, keepdims=True)
    # three opposite normals can cancel: any unit vector is as good then
    return np.where(length > 0, mean / np.where(length > 0, length, 1.0), [0.0, 0.0, 1.0])


def centroid_normals(normals):
    """The centroid normal of each triangle of raw vertex ``normals``
    (T, 3, 3): the mean of the three, renormalized, in NORMAL (T, 3). The
    adaptive test lights it in the vertex stage (docs/quality.md): it is the
    normal a Phong pixel at the centroid lights, the interpolated one
    normalized, and the vertex stage's light unit does not normalize."""
    return NORMAL.quantize(_unit_mean(NORMAL.to_float(normals)))


def normal_spread(normals):
    """Per triangle of raw vertex ``normals`` (T, 3, 3), the largest angle
    (radians) between its centroid normal and a vertex normal. Every normal
    a Phong pixel of the triangle lights lies within this angle of one of
    its vertex normals (for the small triangles of a mesh, where the sphere
    is nearly flat): no point of a triangle is farther from its nearest
    vertex than the radius of the smallest circle around the three, and
    the circle about the centroid through the farthest vertex is no
    smaller. The adaptive test's T is derived from it
    (:func:`~hshade.model.scene.mode_threshold`)."""
    vertex = NORMAL.to_float(normals).reshape(-1, 3, 3)
    vertex = vertex / np.maximum(np.linalg.norm(vertex, axis=2, keepdims=True), 1e-12)
    cosines = np.einsum("tvk,tk->tv", vertex, _unit_mean(vertex))
    return np.arccos(np.clip(cosines, -1.0, 1.0)).max(axis=1, initial=0.0)


def command_faces(quantized, modes):
    """The ``face`` field of each triangle command of ``quantized`` in
    ``modes`` (one per triangle): the centroid normal in adaptive mode, the
    face normal otherwise."""
    adaptive = np.asarray(modes) == MODE_NUMBERS["adaptive"]
    face = np.asarray(quantized.face, np.int64).reshape(len(quantized), 3)
    if not adaptive.any():
        return face
    normals = np.asarray(quantized.normals, np.int64).reshape(len(quantized), 3, 3)
    return np.where(adaptive[:, None], centroid_normals(normals), face)


def check_subpixel_bits(value):
    """``value`` if it is a number of subpixel bits, 0..MAX_SUBPIXEL_BITS;
    a one-line ``ValueError`` (``TypeError`` for a non-integer) naming it
    otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"subpixel_bits must be an integer, not {value!r}")
    if not 0 <= value <= MAX_SUBPIXEL_BITS:
        raise ValueError(f"subpixel_bits must be from 0 to {MAX_SUBPIXEL_BITS}, not {value}")
    return int(value)


def quantize(geometry, subpixel_bits=0):
    """Clip the triangles to the range of the vertex formats
    (:func:`~.clip.clip_geometry` to :func:`~.clip.format_box` of
    ``subpixel_bits``: a triangle that fits is kept as it is), then round
    screen positions to ``subpixel_bits`` fractional bits (raw =
    floor(xy 2^S + 1/2); whole pixels with 0), depth to
    :data:`~hshade.formats.SCREEN_DEPTH` and normals to
    :data:`~hshade.formats.NORMAL`.

    The clip is here, not in a step of its own before it, because its planes
    are the limits of these formats: every triangle that reaches the hardware
    is rounded here, from a mesh or made by hand, so none can miss the clip.
    The clipped float triangles go with the rounded ones, for the ideal
    renderer.
    """
    bits = check_subpixel_bits(subpixel_bits)
    clipped, source = clip_geometry(geometry, format_box(bits))
    return QuantizedGeometry(
        xy=screen_format(bits).quantize(clipped.xy),
        z=SCREEN_DEPTH.quantize(clipped.depth),
        normals=NORMAL.quantize(clipped.normals),
        face=NORMAL.quantize(clipped.face),
        geometry=clipped,
        subpixel_bits=bits,
        source=np.asarray(source, np.int64))
