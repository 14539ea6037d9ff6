"""The float64 "ideal" renderer: the quality yardstick.

It shares no arithmetic with the fixed-point model, only the scene set-up:
the same clipped triangles (:func:`hshade.model.host.quantize`), with the
same integer screen positions (so the same pixels are covered, by exact edge
functions and the same top-left rule) and the float64 normals, depths and
lighting before quantization. Shading is exact: flat from the face
normal, Gouraud from exact vertex intensities, Phong with the interpolated
normal renormalized per pixel and an exact power, and the same saturation.
"""

import numpy as np


__all__ = ["MODES", "light_exact", "render_ideal", "psnr"]

MODES = ("flat", "gouraud", "phong", "htest")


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
    """Exact coverage with the top-left rule, in doubled integer units, of
    triangles ``xy`` (T, 3, 2) at samples ``px``, ``py`` of triangles
    ``tri``: ``(inside, swapped, weights, area)``, with ``swapped`` (T,)
    where the vertices were reordered clockwise, the three edge functions
    at the samples and the doubled area (T,; 0 for a triangle that covers
    nothing).

    A triangle is taken clockwise on screen (y down); a sample exactly on an
    edge is inside when the edge is a top edge (horizontal, the interior
    below it) or a left edge (going up on screen).
    """
    v = np.asarray(xy, dtype=np.int64) * 2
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


def render_ideal(scene, quantized, mode, *, threshold):
    """Render the triangles of ``quantized`` (a
    :class:`~hshade.model.host.QuantizedGeometry`) in float64, with the size
    and lighting of ``scene``; returns ``(rgb, covered, polygons_phong)`` with
    ``rgb`` in 0..255 (float), ``covered`` the written pixels, and the number
    of polygons the H-test sent to Phong (of those that cover a pixel).

    Depths and normals are the float ones the rounded triangles came from,
    after clipping (``quantized.geometry``), not ``scene.geometry``'s: a
    clipped triangle is several triangles, with vertices of their own.

    Every triangle is rendered at once: the samples of each one's bounding
    box, then at each pixel the nearest covering sample, the first in
    triangle order among equal depths (a later one must be nearer to
    replace it)."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, not {mode!r}")
    if quantized.geometry is None:
        raise ValueError("render_ideal needs the float triangles that quantized was rounded "
                         "from: make it with hshade.model.host.quantize")
    size, lighting, geo = scene.size, scene.lighting, quantized.geometry
    rgb = np.zeros((size, size, 3))
    covered = np.zeros((size, size), bool)
    xy = np.asarray(quantized.xy, np.int64).reshape(-1, 3, 2)
    lo = np.clip(xy.min(axis=1), 0, size)
    hi = np.clip(xy.max(axis=1) + 1, 0, size)
    boxed = np.flatnonzero(np.all(hi > lo, axis=1))
    if len(boxed) == 0:
        return rgb, covered, 0
    # the samples of every bounding box, triangle by triangle, row by row
    w, h = (hi - lo)[boxed].T
    counts = w * h
    tri = np.repeat(boxed, counts)
    k = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    px = lo[tri, 0] + k % np.repeat(w, counts)
    py = lo[tri, 1] + k // np.repeat(w, counts)
    inside, swapped, weights, area = _covers(xy, tri, 2 * px + 1, 2 * py + 1)
    sample = np.flatnonzero(inside)
    tri, px, py = tri[sample], px[sample], py[sample]
    # vertex order[k] of the clockwise triangle: its barycentric weight is
    # the edge opposite it
    order = np.where(swapped[tri][:, None], [0, 2, 1], [0, 1, 2])
    bary = np.stack([weights[1][sample], weights[2][sample], weights[0][sample]],
                    axis=-1) / area[tri][:, None]
    normals = np.take_along_axis(geo.normals[tri], order[:, :, None], axis=1)
    z = np.einsum("pk,pk->p", bary, np.take_along_axis(geo.depth[tri], order, axis=1))
    vertex_rgb, vertex_nh = light_exact(normals, lighting)
    drawn = np.unique(tri)
    if mode == "htest":
        tri_phong = np.zeros(len(xy), bool)
        tri_phong[tri] = np.any(vertex_nh > threshold, axis=1)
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
    # per pixel the nearest sample, the first of equal depths
    pixel = py * size + px
    by = np.lexsort((np.arange(len(pixel)), z, pixel))
    first = np.r_[True, pixel[by][1:] != pixel[by][:-1]]
    win = by[first]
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
