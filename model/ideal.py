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


def _covers(xy, px, py):
    """Exact coverage with the top-left rule, in doubled integer units.

    The triangle is taken clockwise on screen (y down); a sample exactly on an
    edge is inside when the edge is a top edge (horizontal, the interior
    below it) or a left edge (going up on screen).
    """
    v = np.asarray(xy, dtype=np.int64) * 2
    area = _edge(*v[0], *v[1], *v[2])
    if area == 0:
        return np.zeros(px.shape, bool), None
    if area < 0:                        # make it clockwise on screen
        v = v[[0, 2, 1]]
        area = -area
    inside = np.ones(px.shape, bool)
    weights = []
    for i in range(3):
        a, b = v[i], v[(i + 1) % 3]
        e = _edge(*a, *b, px, py)
        dx, dy = b[0] - a[0], b[1] - a[1]
        top_left = (dy == 0 and dx > 0) or dy < 0
        inside &= (e > 0) | ((e == 0) & top_left)
        weights.append(e)
    return inside, (v, weights, area)


def render_ideal(scene, quantized, mode, *, threshold):
    """Render the triangles of ``quantized`` (a
    :class:`~hshade.model.host.QuantizedGeometry`) in float64, with the size
    and lighting of ``scene``; returns ``(rgb, covered, polygons_phong)`` with
    ``rgb`` in 0..255 (float), ``covered`` the written pixels, and the number
    of polygons the H-test sent to Phong.

    Depths and normals are the float ones the rounded triangles came from,
    after clipping (``quantized.geometry``), not ``scene.geometry``'s: a
    clipped triangle is several triangles, with vertices of their own."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, not {mode!r}")
    if quantized.geometry is None:
        raise ValueError("render_ideal needs the float triangles that quantized was rounded "
                         "from: make it with hshade.model.host.quantize")
    size, lighting, geo = scene.size, scene.lighting, quantized.geometry
    rgb = np.zeros((size, size, 3))
    depth = np.full((size, size), np.inf)
    covered = np.zeros((size, size), bool)
    phong_count = 0
    for t in range(len(geo)):
        xy = quantized.xy[t]
        lo = np.clip(xy.min(axis=0), 0, size)
        hi = np.clip(xy.max(axis=0) + 1, 0, size)
        if np.any(hi <= lo):
            continue
        py, px = np.mgrid[lo[1]:hi[1], lo[0]:hi[0]]
        inside, frame = _covers(xy, 2 * px + 1, 2 * py + 1)
        if frame is None or not inside.any():
            continue
        v, weights, area = frame
        order = [0, 1, 2] if np.array_equal(v[1], 2 * xy[1]) else [0, 2, 1]
        # barycentric weight of vertex order[k] is the edge opposite it
        bary = np.stack([weights[1], weights[2], weights[0]], axis=-1) / area
        normals = geo.normals[t][order]
        z = bary @ geo.depth[t][order]
        vertex_rgb, vertex_nh = light_exact(normals, lighting)
        use = mode
        if mode == "htest":
            use = "phong" if np.any(vertex_nh > threshold) else "gouraud"
            phong_count += use == "phong"
        if use == "flat":
            color = np.broadcast_to(light_exact(geo.face[t], lighting)[0], bary.shape)
        elif use == "gouraud":
            color = bary @ vertex_rgb
        else:
            n = bary @ normals
            n /= np.linalg.norm(n, axis=-1, keepdims=True)
            color = light_exact(n, lighting)[0]
        ys, xs = py[inside], px[inside]
        nearer = z[inside] < depth[ys, xs]
        ys, xs = ys[nearer], xs[nearer]
        depth[ys, xs] = z[inside][nearer]
        rgb[ys, xs] = color[inside][nearer] * 255.0
        covered[ys, xs] = True
    return rgb, covered, phong_count


def psnr(a, b, mask=None):
    """PSNR in dB of two 0..255 images over ``mask`` (all pixels if None);
    ``inf`` if they are equal."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if mask is not None:
        a, b = a[mask], b[mask]
    mse = np.mean((a - b) ** 2)
    return float("inf") if mse == 0 else float(10 * np.log10(255.0 ** 2 / mse))
