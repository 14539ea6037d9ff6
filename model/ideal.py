"""The float64 "ideal" renderer: the quality yardstick.

It shares no arithmetic with the fixed-point model, only the scene set-up:
the same clipped triangles (:func:`hshade.model.host.quantize`), with the
float64 normals, depths and lighting before quantization, and screen
positions of one of two kinds (:data:`GEOMETRIES`):

- ``"rounded"``: the fixed-point positions the hardware takes (whole pixels,
  or S subpixel bits), so the same pixels are covered, by exact edge
  functions and the same top-left rule: the edge functions are computed in
  integers of 2^-(S+1) pixel (pixel centres are odd multiples of 2^S of
  them), exact in int64;
- ``"float"``: the clipped float64 positions they were rounded from, so that
  what the rounding of positions moves (edges, coverage) counts as error
  too.

Shading is exact: flat from the face normal, Gouraud from exact vertex
intensities, Phong with the interpolated normal renormalized per pixel and
an exact power, and the same saturation.
"""

import numpy as np

from ..formats import DIFFUSE_LIMIT


__all__ = ["MODES", "GEOMETRIES", "light_exact", "render_ideal", "ideal_owners", "psnr"]

MODES = ("flat", "gouraud", "phong", "htest", "adaptive")
#: The screen positions the ideal renderer may take (see the module's doc).
GEOMETRIES = ("rounded", "float")


def light_exact(normals, lighting):
    """Eq. 1 for unit ``normals`` (..., 3): RGB in [0, 1] and the H-test
    flag N·H > T. Back-facing normals (L·N <= 0) get neither diffuse nor
    specular, as in the light unit."""
    ln = normals @ lighting.L
    nh = normals @ lighting.H
    front = ln > 0
    diffuse = np.where(front, ln, 0.0)
    specular = np.where(front & (nh > 0), np.maximum(nh, 0.0) ** lighting.shininess, 0.0)
    rgb = (np.asarray(lighting.ambient) + diffuse[..., None] * np.asarray(lighting.diffuse)
           + specular[..., None] * np.asarray(lighting.specular))
    return np.clip(rgb, 0.0, 1.0), nh


def _edge(ax, ay, bx, by, px, py):
    return (bx - ax) * (py - ay) - (by - ay) * (px - ax)


def _covers(xy, tri, px, py):
    """Coverage with the top-left rule of triangles ``xy`` (T, 3, 2) at
    samples ``px``, ``py`` of triangles ``tri``, the samples in units of half
    a unit of ``xy`` (a centre is 2x + 1 for whole pixels, (2x + 1) 2^S for
    S subpixel bits): ``(inside, swapped, weights, area)``, with ``swapped``
    (T,) where the vertices were reordered clockwise, the three edge
    functions at the samples and the doubled area (T,; 0 for a triangle that
    covers nothing). Integer ``xy`` is taken in int64, exactly; float ``xy``
    in float64.

    A triangle is taken clockwise on screen (y down); a sample exactly on an
    edge is inside when the edge is a top edge (horizontal, dy = 0, going
    right, the interior below it) or a left edge (going up on screen); one
    on a vertex must pass both edges' rules.
    """
    xy = np.asarray(xy)
    v = xy.astype(np.int64 if np.issubdtype(xy.dtype, np.integer) else np.float64) * 2
    area = _edge(*v[:, 0].T, *v[:, 1].T, *v[:, 2].T)
    swapped = area < 0                       # make it clockwise on screen
    v = np.where(swapped[:, None, None], v[:, [0, 2, 1]], v)
    area = np.abs(area)
    inside = (area != 0)[tri]
    weights = []
    for i in range(3):
        a, b = v[:, i], v[:, (i + 1) % 3]
        dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
        top_left = ((dy == 0) & (dx > 0)) | (dy < 0)
        # the edge function, the same integers as _edge, from the
        # triangle's numbers gathered to its samples
        e = dx[tri] * (py - a[tri, 1]) - dy[tri] * (px - a[tri, 0])
        inside &= (e > 0) | ((e == 0) & top_left[tri])
        weights.append(e)
    return inside, swapped, weights, area


def _positions(quantized, geometry):
    """The triangles' positions for :func:`_covers` and the units of a pixel
    in them: the raw fixed-point ones (2^S units) or the float pixels (1)."""
    if geometry not in GEOMETRIES:
        raise ValueError(f"geometry must be one of {GEOMETRIES}, not {geometry!r}")
    if quantized.geometry is None:
        raise ValueError("render_ideal needs the float triangles that quantized was rounded "
                         "from: make it with hshade.model.host.quantize")
    if geometry == "float":
        return np.asarray(quantized.geometry.xy, np.float64).reshape(-1, 3, 2), 1
    bits = getattr(quantized, "subpixel_bits", 0)
    return np.asarray(quantized.xy, np.int64).reshape(-1, 3, 2), 1 << bits


def _samples(scene, quantized, geometry):
    """Every covered sample of every triangle: the triangle, the pixel, the
    vertex order of the clockwise triangle and the barycentric weights (in
    that order), or ``None`` if no triangle's box meets the frame.

    The samples are those of each triangle's bounding box (the pixels whose
    centres may lie in it), triangle by triangle, row by row."""
    size = scene.size
    xy, one = _positions(quantized, geometry)
    pixels = xy / one
    lo = np.clip(np.floor(pixels.min(axis=1)), 0, size).astype(np.int64)
    hi = np.clip(np.floor(pixels.max(axis=1)) + 1, 0, size).astype(np.int64)
    boxed = np.flatnonzero(np.all(hi > lo, axis=1))
    if len(boxed) == 0:
        return None
    w, h = (hi - lo)[boxed].T
    counts = w * h
    tri = np.repeat(boxed, counts)
    k = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    px = lo[tri, 0] + k % np.repeat(w, counts)
    py = lo[tri, 1] + k // np.repeat(w, counts)
    inside, swapped, weights, area = _covers(xy, tri, (2 * px + 1) * one, (2 * py + 1) * one)
    sample = np.flatnonzero(inside)
    tri, px, py = tri[sample], px[sample], py[sample]
    # vertex order[k] of the clockwise triangle: its barycentric weight is
    # the edge opposite it
    order = np.where(swapped[tri][:, None], [0, 2, 1], [0, 1, 2])
    bary = np.stack([weights[1][sample], weights[2][sample], weights[0][sample]],
                    axis=-1) / area[tri][:, None]
    return tri, px, py, order, bary


def _nearest(pixel, z):
    """The sample shown at each pixel: the nearest, the first in triangle
    order among equal depths (a later one must be nearer to replace it)."""
    by = np.lexsort((np.arange(len(pixel)), z, pixel))
    first = np.r_[True, pixel[by][1:] != pixel[by][:-1]]
    return by[first]


def _depths(quantized, tri, order, bary):
    depth = quantized.geometry.depth
    return np.einsum("pk,pk->p", bary, np.take_along_axis(depth[tri], order, axis=1))


def ideal_owners(scene, quantized, *, geometry="rounded"):
    """Per pixel (size, size), the triangle of ``quantized`` that the ideal
    renderer shows there (its index), -1 where none covers it: the
    coverage and depth test of :func:`render_ideal`, which no mode
    changes."""
    owner = np.full(scene.size * scene.size, -1, np.int64)
    found = _samples(scene, quantized, geometry)
    if found is not None:
        tri, px, py, order, bary = found
        pixel = py * scene.size + px
        win = _nearest(pixel, _depths(quantized, tri, order, bary))
        owner[pixel[win]] = tri[win]
    return owner.reshape(scene.size, scene.size)


def _tested_phong(normals, lighting, mode, threshold, diffuse_limit):
    """Per triangle of unit vertex ``normals`` (T, 3, 3), the float64 test
    of ``mode``: any vertex N·H > T (``htest``), or that or the centroid's
    colour more than ``diffuse_limit`` LSB from the mean of the vertices'
    in a channel (``adaptive``)."""
    vertex_rgb, vertex_nh = light_exact(normals, lighting)
    phong = np.any(vertex_nh > threshold, axis=1)
    if mode == "adaptive":
        centroid = normals.mean(axis=1)
        centroid /= np.linalg.norm(centroid, axis=-1, keepdims=True)
        mean = vertex_rgb.mean(axis=1)
        phong |= np.any(np.abs(light_exact(centroid, lighting)[0] - mean) * 255.0
                        > float(diffuse_limit), axis=1)
    return phong


def render_ideal(scene, quantized, mode, *, threshold, geometry="rounded",
                 diffuse_limit=DIFFUSE_LIMIT):
    """Render the triangles of ``quantized`` (a
    :class:`~hshade.model.host.QuantizedGeometry`) in float64, with the size
    and lighting of ``scene``; returns ``(rgb, covered, polygons_phong)`` with
    ``rgb`` in 0..255 (float), ``covered`` the written pixels, and the number
    of polygons the H-test (or the adaptive test, with ``diffuse_limit``
    its E) sent to Phong (of those that cover a pixel).

    ``geometry`` picks the screen positions (:data:`GEOMETRIES`): the
    rounded ones the hardware takes (the default) or the float ones they
    were rounded from. Depths and normals are the float ones the rounded
    triangles came from, after clipping (``quantized.geometry``), not
    ``scene.geometry``'s: a clipped triangle is several triangles, with
    vertices of their own.

    Every triangle is rendered at once: the samples of each one's bounding
    box, then at each pixel the nearest covering sample, the first in
    triangle order among equal depths."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, not {mode!r}")
    size, lighting, geo = scene.size, scene.lighting, quantized.geometry
    rgb = np.zeros((size, size, 3))
    covered = np.zeros((size, size), bool)
    found = _samples(scene, quantized, geometry)
    if found is None:
        return rgb, covered, 0
    tri, px, py, order, bary = found
    normals = np.take_along_axis(geo.normals[tri], order[:, :, None], axis=1)
    z = _depths(quantized, tri, order, bary)
    vertex_rgb, vertex_nh = light_exact(normals, lighting)
    drawn = np.unique(tri)
    if mode in ("htest", "adaptive"):
        tri_phong = np.zeros(len(quantized), bool)
        tri_phong[tri] = _tested_phong(normals, lighting, mode, threshold, diffuse_limit)
        use_phong = tri_phong[tri]
        phong_count = int(tri_phong[drawn].sum())
    else:
        use_phong = np.full(len(tri), mode == "phong")
        phong_count = 0
    if mode == "flat":
        color = light_exact(np.asarray(geo.face)[tri], lighting)[0]
    else:
        color = np.einsum("pk,pkc->pc", bary, vertex_rgb)
        if use_phong.any():
            n = np.einsum("pk,pkc->pc", bary[use_phong], normals[use_phong])
            n /= np.linalg.norm(n, axis=-1, keepdims=True)
            color[use_phong] = light_exact(n, lighting)[0]
    pixel = py * size + px
    win = _nearest(pixel, z)
    rgb.reshape(-1, 3)[pixel[win]] = color[win] * 255.0
    covered.reshape(-1)[pixel[win]] = True
    return rgb, covered, phong_count


def psnr(a, b, mask=None):
    """PSNR in dB of two 0..255 images over ``mask`` (all pixels if None);
    ``inf`` if they are equal."""
    diff = np.asarray(a, np.float64) - np.asarray(b, np.float64)
    if mask is not None:
        diff = diff[mask]
    mse = np.mean(diff ** 2)
    return float("inf") if mse == 0 else float(10 * np.log10(255.0 ** 2 / mse))
