"""Image quality of the fixed-point model against the float64 ideal, and the
H-test's trade-off between Phong polygons and quality.

Every figure is measured when asked: each scene is rendered by the model
(:func:`hshade.model.shader.shade_geometry`) and by the ideal renderer
(:func:`hshade.model.ideal.render_ideal`) from the same triangles, and
compared over the pixels either covers. The ideal takes the positions the
model takes (``geometry="rounded"``: the figures are those of the shading
arithmetic) or the float ones they were rounded from (``"float"``: the
rounding of the positions to the module's subpixel bits counts too); the
coverage figures (:func:`coverage_quality`) say how many edge pixels the
rounding moves.

Each image is rendered once per scene and shininess (:class:`SceneRenders`).
The threshold sweep does not render the H-test at every T: a polygon is
rasterized and lit the same whether the H-test or the mode sends it to
Phong or to Gouraud, and the depth test sees the same depths in every mode,
so the H-test image at any T is, pixel by pixel, the all-Phong image where
the visible polygon goes Phong and the all-Gouraud image elsewhere
(:func:`compose_htest`; ``tests/test_quality.py`` checks it against the
rendered H-test image). The decision per polygon is the model's vertex
stage at that T.
"""

import dataclasses
import math

import numpy as np

from ..formats import DIFFUSE_LIMIT, DIFFUSE_LIMIT_BOUND, MODE_NUMBERS, ShaderConfig
from .host import Camera, centroid_normals
from .ideal import GEOMETRIES, ideal_owners, psnr, render_ideal
from .light import LightSetup
from .scene import Lighting, _mesh_scene, auto_threshold, builtin_scene, mode_threshold
from .shader import shade_geometry
from .vertex import ADAPTIVE, HTEST, vertex_stage


__all__ = ["QUALITY_SCENES", "SHININESS", "SceneRenders", "render_pair", "scene_quality",
           "edge_pixels", "coverage_quality",
           "phong_quality", "threshold_sweep", "visible_polygons", "compose_htest",
           "quality_report", "plot_sweeps", "polygon_spread", "spread_threshold",
           "diffuse_error", "htest_experiments", "plot_htest_cases", "adaptive_at",
           "UNTUNED_SCENES", "TESTED_MODES"]

#: Two of the built-in scenes and one more trimesh primitive.
QUALITY_SCENES = ("sphere", "torus", "capsule")

#: Meshes no rule of this module was tuned on: an icosphere of another
#: subdivision than ``sphere``'s, and an ellipsoid (that icosphere
#: stretched: curvature that changes over the surface).
UNTUNED_SCENES = ("icosphere3", "ellipsoid")

#: The modes whose polygons a test sends to Phong or Gouraud (their images
#: depend on the threshold).
TESTED_MODES = ("htest", "adaptive")
SHININESS = (8, 32, 128)
MODES = MODE_NUMBERS


def _trimesh_shape(name):
    """The trimesh meshes of the quality scenes that are not built in."""
    import trimesh
    if name == "capsule":
        return trimesh.creation.capsule(radius=0.5, height=1.0, count=[24, 12])
    mesh = trimesh.creation.icosphere(subdivisions=3)
    if name == "ellipsoid":
        mesh.apply_scale([1.0, 0.6, 0.8])
    return mesh


def _scene(name, size, shininess, subpixel_bits=0):
    if name in ("capsule",) + UNTUNED_SCENES:
        scene = _mesh_scene(name, _trimesh_shape(name), size, Lighting(),
                            Camera(azimuth=30, elevation=60, fill=0.9))
    else:
        scene = builtin_scene(name, size)
    return dataclasses.replace(scene, lighting=dataclasses.replace(scene.lighting,
                                                                   shininess=shininess),
                               subpixel_bits=subpixel_bits)


class SceneRenders:
    """The model's and the ideal's renders of one scene, each made once:
    the scene's triangles rounded to its ``subpixel_bits``, the ideal's
    from their ``geometry`` (:data:`~hshade.model.ideal.GEOMETRIES`).

    The threshold only matters to the H-test (the other modes ignore it), so
    it is part of the key of an H-test render only.
    """

    def __init__(self, scene, geometry="rounded"):
        if geometry not in GEOMETRIES:
            raise ValueError(f"geometry must be one of {GEOMETRIES}, not {geometry!r}")
        self.scene, self.geometry = scene, geometry
        self.quantized = scene.quantize()
        self._model, self._ideal = {}, {}

    def threshold(self, mode):
        """The T the host sets for a frame of this scene in ``mode``
        (:func:`~hshade.model.scene.mode_threshold`)."""
        return mode_threshold(self.scene.lighting, mode, self.quantized.normals)

    def setup(self, threshold):
        return LightSetup.from_lighting(self.scene.lighting, threshold=threshold)

    def model(self, mode, threshold, normalize=True):
        """The model's :class:`~hshade.model.shader.ShadeRun`."""
        key = (mode, threshold if mode in TESTED_MODES else None, normalize)
        if key not in self._model:
            self._model[key] = shade_geometry(
                self.quantized, MODES[mode], self.setup(threshold),
                ShaderConfig(width=self.scene.width, height=self.scene.height,
                             normalize=normalize, subpixel_bits=self.scene.subpixel_bits))
        return self._model[key]

    def ideal(self, mode, threshold):
        """``(rgb, covered, phong_polygons)`` of the ideal renderer."""
        key = (mode, threshold if mode in TESTED_MODES else None)
        if key not in self._ideal:
            self._ideal[key] = render_ideal(self.scene, self.quantized, mode, threshold=threshold,
                                            geometry=self.geometry)
        return self._ideal[key]

    def owners(self):
        """Per pixel, the triangle the model shows and the one the ideal
        shows (-1 where none): coverage and depth, the same in every mode."""
        if "owners" not in self._ideal:
            model = visible_polygons(self.model("gouraud", 0.0))
            self._ideal["owners"] = model, ideal_owners(self.scene, self.quantized,
                                                        geometry=self.geometry)
        return self._ideal["owners"]

    def pair(self, mode, threshold, normalize=True):
        """As :func:`render_pair`."""
        run = self.model(mode, threshold, normalize)
        ideal, covered, ideal_phong = self.ideal(mode, threshold)
        model = run.buffers.rgb.astype(np.float64)
        mask = covered | (run.buffers.depth < run.buffers.cfg.clear_depth)
        return model, ideal, mask, run.phong_polygons, ideal_phong, len(self.quantized)

    def htest_phong(self, threshold):
        """Per polygon, whether the model's vertex stage sends it to Phong in
        H-test mode at ``threshold``."""
        q = self.quantized
        _, phong = vertex_stage(q.normals, q.face, np.full(len(q), HTEST), self.setup(threshold))
        return phong

    def adaptive_phong(self, threshold, diffuse_limit=DIFFUSE_LIMIT):
        """Per polygon, whether the model's vertex stage sends it to Phong in
        adaptive mode at ``threshold`` and E = ``diffuse_limit``."""
        q = self.quantized
        _, phong = vertex_stage(q.normals, centroid_normals(q.normals),
                                np.full(len(q), ADAPTIVE), self.setup(threshold),
                                diffuse_limit=diffuse_limit)
        return phong

    def tested_phong(self, mode, threshold):
        """:meth:`htest_phong` or :meth:`adaptive_phong` of ``mode``."""
        return self.htest_phong(threshold) if mode == "htest" else self.adaptive_phong(threshold)


def render_pair(scene, mode, *, threshold, normalize=True):
    """The model's image and the ideal's, the pixels either covers, the
    Phong polygon counts of each and the number of polygons."""
    return SceneRenders(scene).pair(mode, threshold, normalize)


def visible_polygons(run):
    """Per pixel of ``run``'s buffers (height, width), the number of the
    polygon whose fragment was written last (the visible one), -1 where none
    was."""
    cfg = run.buffers.cfg
    visible = np.full(cfg.height * cfg.width, -1, np.int64)
    if run.polygons >= 1 << 16:
        raise ValueError("visible_polygons: more polygons than the 16-bit polygon tag counts")
    frags = run.fragment_arrays
    passed = frags.passed.astype(bool)
    if passed.any():
        pixel, poly = (frags.y * cfg.width + frags.x)[passed], frags.poly[passed]
        order = np.argsort(pixel, kind="stable")
        pixel, poly = pixel[order], poly[order]
        last = np.r_[pixel[1:] != pixel[:-1], True]
        visible[pixel[last]] = poly[last]
    return visible.reshape(cfg.height, cfg.width)


def compose_htest(phong_run, gouraud_run, visible, phong):
    """The image of the H-test that sends the polygons with ``phong`` true
    to Phong and the others to Gouraud, from the all-Phong and all-Gouraud
    runs and the polygon visible at each pixel (:func:`visible_polygons`)."""
    phong = np.asarray(phong, bool)
    use = (visible >= 0) & phong[np.maximum(visible, 0)]
    return np.where(use[..., None], phong_run.buffers.rgb, gouraud_run.buffers.rgb).astype(
        np.float64)


def edge_pixels(owner):
    """The edge pixels of an owner map (-1 for no triangle): those whose
    3 x 3 neighbourhood, within the frame, holds more than one value (two
    triangles, or a triangle and the background)."""
    # beyond the frame, the nearest pixel: in the neighbourhood already
    padded = np.pad(owner, 1, mode="edge")
    height, width = owner.shape
    edge = np.zeros(owner.shape, bool)
    for dy in range(3):
        for dx in range(3):
            edge |= padded[dy:dy + height, dx:dx + width] != owner
    return edge


def coverage_quality(renders):
    """How the model's coverage differs from the ideal's at the edges.

    ``edge_pixels``: the edge pixels of the ideal's owner map
    (:func:`edge_pixels`); ``edge_pixel_diff``: the fraction of them where
    the model shows another triangle than the ideal, or covers a pixel the
    ideal does not or the reverse. ``silhouette_pixels`` and
    ``silhouette_pixel_diff``: the same for the edge pixels next to the
    background, counting only covered against uncovered. ``covered_model``
    and ``covered_ideal``: the covered pixels of each."""
    model, ideal = renders.owners()
    edge = edge_pixels(ideal)
    silhouette = edge_pixels(ideal >= 0)
    differ, uncovered = model != ideal, (model >= 0) != (ideal >= 0)
    count, outline = int(edge.sum()), int(silhouette.sum())
    return {"edge_pixels": count,
            "edge_pixel_diff": round(int((differ & edge).sum()) / count, 4) if count else 0.0,
            "silhouette_pixels": outline,
            "silhouette_pixel_diff": (round(int((uncovered & silhouette).sum()) / outline, 4)
                                      if outline else 0.0),
            "covered_model": int((model >= 0).sum()), "covered_ideal": int((ideal >= 0).sum())}


def _figures(a, b, mask):
    return {"psnr_db": round(psnr(a, b, mask), 2),
            "max_err_lsb": round(float(np.abs(a - b)[mask].max()), 2)}


def scene_quality(name, size, shininess, *, normalize=True, renders=None):
    """Every mode against the ideal; the H-test also against all-Phong."""
    renders = renders or SceneRenders(_scene(name, size, shininess))
    out = {}
    images = {}
    for mode in MODES:
        threshold = renders.threshold(mode)
        model, ideal, mask, phong, _, count = renders.pair(mode, threshold, normalize)
        images[mode] = (model, ideal, mask)
        out[mode] = _figures(model, ideal, mask)
        if mode in TESTED_MODES:
            out[mode]["phong_fraction"] = round(phong / count, 4)
            out[mode]["threshold"] = round(threshold, 4)
    out["adaptive"]["diffuse_limit_lsb"] = _lsb(DIFFUSE_LIMIT)
    ph_model, ph_ideal, ph_mask = images["phong"]
    for mode in TESTED_MODES:
        model, _, mask = images[mode]
        out[mode]["psnr_vs_phong_db"] = _db(psnr(model, ph_model, mask | ph_mask))
        out[mode]["psnr_vs_ideal_phong_db"] = _db(psnr(model, ph_ideal, mask | ph_mask))
    return out


def adaptive_at(renders, diffuse_limit):
    """The adaptive test at E = ``diffuse_limit`` (and its T,
    :func:`~hshade.model.scene.mode_threshold`), composed from the all-Phong
    and all-Gouraud renders as the sweep's images are: its Phong fraction
    and PSNR against all-Phong. The report measures the bound from the
    quality target (:data:`~hshade.formats.DIFFUSE_LIMIT_BOUND`) with it."""
    threshold = renders.threshold("adaptive")
    phong_run, gouraud_run = renders.model("phong", 0.0), renders.model("gouraud", 0.0)
    phong_model, _, mask, *_ = renders.pair("phong", 0.0)
    phong = renders.adaptive_phong(threshold, diffuse_limit)
    model = compose_htest(phong_run, gouraud_run, visible_polygons(phong_run), phong)
    return {"diffuse_limit_lsb": _lsb(diffuse_limit), "threshold": round(threshold, 4),
            "phong_fraction": round(int(phong.sum()) / len(phong), 4),
            "psnr_vs_phong_db": _db(psnr(model, phong_model, mask))}


def phong_quality(name, size, shininess, *, normalize=True, renders=None):
    """The Phong mode alone against the ideal (``{psnr_db, max_err_lsb}``)."""
    renders = renders or SceneRenders(_scene(name, size, shininess))
    model, ideal, mask, *_ = renders.pair("phong", auto_threshold(renders.scene.lighting),
                                          normalize)
    return _figures(model, ideal, mask)


def _lsb(limit):
    """An E for the report: LSB as a float (E is a whole number of thirds)."""
    return round(float(limit), 4)


def _db(value):
    """A PSNR for the report: ``None`` (JSON null) when the images are equal."""
    return round(value, 2) if math.isfinite(value) else None


def threshold_sweep(name, size, shininess, thresholds=None, *, renders=None, mode="htest"):
    """Phong fraction and PSNR against the fixed-point all-Phong image of
    ``mode``'s test (:data:`TESTED_MODES`), for T from 0 to 1
    (``psnr_vs_phong_db`` None where the images are equal)."""
    renders = renders or SceneRenders(_scene(name, size, shininess))
    thresholds = np.linspace(0.0, 1.0, 21) if thresholds is None else thresholds
    phong_model, _, mask, *_ = renders.pair("phong", 0.0)
    phong_run, gouraud_run = renders.model("phong", 0.0), renders.model("gouraud", 0.0)
    visible = visible_polygons(phong_run)
    if not np.array_equal(visible, visible_polygons(gouraud_run)):
        raise AssertionError("the Phong and Gouraud renders do not show the same polygons")
    rows = []
    for t in thresholds:
        phong = renders.tested_phong(mode, float(t))
        model = compose_htest(phong_run, gouraud_run, visible, phong)
        rows.append({"threshold": round(float(t), 4),
                     "phong_fraction": round(int(phong.sum()) / len(phong), 4),
                     "psnr_vs_phong_db": _db(psnr(model, phong_model, mask))})
    return rows


def quality_report(size=64, scenes=QUALITY_SCENES + UNTUNED_SCENES, shininess=SHININESS, *,
                   geometry="rounded", subpixel_bits=0):
    """The figures of ``hshade quality --json``: the model with
    ``subpixel_bits`` against the ideal render of ``geometry``."""
    report = {"size": size, "geometry": geometry, "subpixel_bits": subpixel_bits,
              "diffuse_limit_lsb": _lsb(DIFFUSE_LIMIT), "untuned": [s for s in scenes
                                                            if s in UNTUNED_SCENES],
              "scenes": {}, "normalize_off": {}, "sweeps": {}, "adaptive_sweeps": {},
              "adaptive_bound": {}, "coverage": {}}
    for name in scenes:
        for part in ("scenes", "normalize_off", "sweeps", "adaptive_sweeps", "adaptive_bound"):
            report[part][name] = {}
        for n in shininess:
            renders = SceneRenders(_scene(name, size, n, subpixel_bits), geometry)
            if n == shininess[0]:
                # coverage and depth do not depend on the material
                report["coverage"][name] = coverage_quality(renders)
            report["scenes"][name][str(n)] = scene_quality(name, size, n, renders=renders)
            report["normalize_off"][name][str(n)] = {
                "phong": phong_quality(name, size, n, normalize=False, renders=renders)}
            report["sweeps"][name][str(n)] = threshold_sweep(name, size, n, renders=renders)
            report["adaptive_sweeps"][name][str(n)] = threshold_sweep(
                name, size, n, renders=renders, mode="adaptive")
            report["adaptive_bound"][name][str(n)] = adaptive_at(renders, DIFFUSE_LIMIT_BOUND)
    return report


def plot_sweeps(sweeps, path, adaptive=None, scenes=None):
    """Phong fraction against PSNR (vs all-Phong), one line per scene and
    shininess, as a PNG: the H-test's ``sweeps``, and beside them, with
    ``adaptive`` (the same form), the adaptive test's, each line in the
    same colour in both panels. With ``scenes`` (the report's), a star on
    each line marks the mode at the T the host sets."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    panels = [("H-test", "htest", sweeps)] + (
        [(f"adaptive test, E = {DIFFUSE_LIMIT} LSB", "adaptive", adaptive)]
        if adaptive is not None else [])
    fig, axes = plt.subplots(1, len(panels), figsize=(6.5 * len(panels), 4.8), dpi=110,
                             sharey=True, squeeze=False)
    colours = plt.get_cmap("tab20").colors
    for ax, (title, mode, by_scene) in zip(axes[0], panels):
        lines = [(name, n, rows) for name, by_n in by_scene.items() for n, rows in by_n.items()]
        for k, (name, n, rows) in enumerate(lines):
            _sweep_line(ax, rows, "-", "o", f"{name}, n = {n}", colours[k % len(colours)])
            if scenes is not None:
                _operating_point(ax, scenes[name][n][mode], colours[k % len(colours)])
        ax.axvline(1 / 3, color="grey", linestyle=":", linewidth=1)
        ax.axhline(40, color="grey", linestyle=":", linewidth=1)
        ax.axhline(42, color="grey", linestyle="-.", linewidth=1)
        ax.set_xlabel("fraction of polygons shaded Phong (T swept 0..1; star: the host's T)")
        ax.set_title(f"{title}: Phong polygons against quality", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("PSNR against all-Phong (dB)")
    axes[0][-1].legend(fontsize=6, ncol=3)
    fig.tight_layout()
    fig.savefig(path, format="png")
    plt.close(fig)


def _operating_point(ax, figures, color):
    if figures["psnr_vs_phong_db"] is not None:
        ax.plot([figures["phong_fraction"]], [figures["psnr_vs_phong_db"]], marker="*",
                markersize=11, color=color, markeredgecolor="black", markeredgewidth=0.6)


def _sweep_line(ax, rows, style, marker, label, color=None):
    rows = [r for r in rows if r["psnr_vs_phong_db"] is not None]
    (line,) = ax.plot([r["phong_fraction"] for r in rows], [r["psnr_vs_phong_db"] for r in rows],
                      linestyle=style, marker=marker, markersize=3, label=label, color=color)
    return line


# -- experiments: other per-polygon rules for the H-test -----------------------
#
# Not part of ``hshade quality``: prototypes measured for docs/quality.md.
# Each rule decides on the host, per polygon, from the float64 vertex
# normals; its image is composed like the sweep's (the host could send the
# decision as the polygon's mode, Phong or Gouraud, with no change to the
# module).

def _unit_rows(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _angle(a, b):
    return np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0))


def _grid(steps=16):
    """Barycentric weights (S, 3) on a grid of ``steps`` per edge, the
    vertices and edges included."""
    return np.array([(i, j, steps - i - j) for i in range(steps + 1)
                     for j in range(steps + 1 - i)], np.float64) / steps


def _interior_normals(normals):
    """Unit normals over each triangle (T, S, 3): the vertex normals
    interpolated on :func:`_grid`, renormalized."""
    return _unit_rows(np.einsum("sk,tkc->tsc", _grid(), normals))


def polygon_spread(normals, kind):
    """Per triangle, an angle r (radians) such that every normal inside it
    is within r of one of its vertex normals: ``"edge"`` the largest angle
    between two vertex normals (a bound), ``"tight"`` the largest, over a
    grid inside the triangle, of the angle to the nearest vertex normal."""
    if kind == "edge":
        return np.max([_angle(normals[:, i], normals[:, (i + 1) % 3]) for i in range(3)], axis=0)
    inner = _interior_normals(normals)
    return np.max(np.min(np.stack([_angle(inner, normals[:, None, k]) for k in range(3)]),
                         axis=0), axis=1)


def spread_threshold(threshold, spread):
    """T lowered by the angular size of a polygon: cos(acos T + r). If every
    vertex has N·H <= cos(acos T + r), every normal within r of a vertex has
    N·H <= T."""
    return np.cos(np.minimum(np.arccos(threshold) + spread, np.pi))


def diffuse_error(normals, lighting):
    """Per triangle, the largest difference in 8-bit LSBs, over a grid
    inside it, between Gouraud's diffuse term (the vertices' max(L·N, 0)
    interpolated) and Phong's (max(L·N, 0) of the renormalized interpolated
    normal), on the brightest channel: what going Gouraud costs in the
    diffuse term. Large where the normals spread, and where a polygon
    straddles the terminator (L·N = 0)."""
    phong = np.maximum(_interior_normals(normals) @ lighting.L, 0.0)
    gouraud = _grid() @ np.maximum(normals @ lighting.L, 0.0).T       # (S, T)
    return 255.0 * max(lighting.diffuse) * np.max(np.abs(phong - gouraud.T), axis=1)


def _oracle(phong_img, gouraud_img, visible, count, budget):
    """The ``budget`` polygons whose Gouraud pixels differ most from Phong
    (sum of squares over the pixels they show): the best any per-polygon
    rule with that many Phong polygons can do against all-Phong."""
    err = np.sum((phong_img - gouraud_img) ** 2, axis=-1)
    shown = visible >= 0
    sse = np.bincount(visible[shown], weights=err[shown], minlength=count)
    phong = np.zeros(count, bool)
    if budget:
        phong[np.argsort(-sse, kind="stable")[:budget]] = True
    return phong


def htest_experiments(name, size, shininess, *, renders=None, budget=1 / 3,
                      diffuse_lsb=(4, 8, 12, 16)):
    """Phong fraction and PSNR against the fixed-point all-Phong image of
    per-polygon rules, at the automatic T:

    - ``vertices``: the H-test as built (any vertex N·H > T, the model's
      vertex stage);
    - ``spread_edge``, ``spread_tight``: any vertex N·H > T lowered by the
      polygon's spread (:func:`polygon_spread`, :func:`spread_threshold`);
    - ``interior``: any normal on a grid inside the polygon has N·H > T (the
      highlight test case 1 would make if it saw the whole polygon);
    - ``diffuse_E`` for E in ``diffuse_lsb``: ``vertices``, or Gouraud
      would be more than E LSBs off in the diffuse term somewhere inside
      (:func:`diffuse_error`);
    - ``oracle_budget``, ``oracle_same``: the best choice of ``budget`` of
      the polygons, and of as many as ``vertices`` sends to Phong.

    Also the error of ``vertices`` split: ``without_specular_db`` is its PSNR
    against all-Phong with the same polygon choice but no specular term
    (the part Gouraud loses in the diffuse term alone), and
    ``highlight_error_share`` the share of its squared error at the pixels
    where the ideal specular term is at least one LSB.
    """
    renders = renders or SceneRenders(_scene(name, size, shininess))
    scene, lighting = renders.scene, renders.scene.lighting
    threshold = auto_threshold(lighting)
    phong_run, gouraud_run = renders.model("phong", threshold), renders.model("gouraud", threshold)
    phong_img = phong_run.buffers.rgb.astype(np.float64)
    gouraud_img = gouraud_run.buffers.rgb.astype(np.float64)
    _, _, mask, *_ = renders.pair("phong", threshold)
    visible = visible_polygons(phong_run)
    count = len(renders.quantized)
    # the triangles sent, after the host's clipping: one row per polygon
    normals = _unit_rows(renders.quantized.geometry.normals)
    nh = normals @ lighting.H
    rules = {"vertices": renders.htest_phong(threshold)}
    for kind in ("edge", "tight"):
        lowered = spread_threshold(threshold, polygon_spread(normals, kind))
        rules[f"spread_{kind}"] = np.any(nh > lowered[:, None], axis=1)
    rules["interior"] = np.any(_interior_normals(normals) @ lighting.H > threshold, axis=1)
    diffuse = diffuse_error(normals, lighting)
    for lsb in diffuse_lsb:
        rules[f"diffuse_{lsb:g}"] = rules["vertices"] | (diffuse > lsb)
    rules["oracle_budget"] = _oracle(phong_img, gouraud_img, visible, count,
                                     int(math.floor(budget * count)))
    rules["oracle_same"] = _oracle(phong_img, gouraud_img, visible, count,
                                   int(rules["vertices"].sum()))
    out = {}
    for rule, phong in rules.items():
        img = compose_htest(phong_run, gouraud_run, visible, phong)
        out[rule] = {"phong_fraction": round(int(phong.sum()) / count, 4),
                     "psnr_vs_phong_db": _db(psnr(img, phong_img, mask))}
    # the split of the H-test's error
    dark = SceneRenders(dataclasses.replace(scene, lighting=dataclasses.replace(
        lighting, specular=(0.0, 0.0, 0.0))), renders.geometry)
    dark_phong = dark.model("phong", threshold).buffers.rgb.astype(np.float64)
    dark_img = compose_htest(dark.model("phong", threshold), dark.model("gouraud", threshold),
                             visible, rules["vertices"])
    out["without_specular_db"] = _db(psnr(dark_img, dark_phong, mask))
    shiny = dataclasses.replace(scene, lighting=dataclasses.replace(
        lighting, ambient=(0.0, 0.0, 0.0), diffuse=(0.0, 0.0, 0.0)))
    specular = render_ideal(shiny, renders.quantized, "phong", threshold=threshold,
                            geometry=renders.geometry)[0].max(axis=-1)
    err = np.sum((compose_htest(phong_run, gouraud_run, visible, rules["vertices"])
                  - phong_img) ** 2, axis=-1) * mask
    total = float(err.sum())
    out["highlight_error_share"] = (round(float(err[specular >= 1.0].sum()) / total, 3)
                                    if total else None)
    return out


def plot_htest_cases(path, size=64):
    """The picture of docs/quality.md: what the H-test (automatic T) loses
    against all-Phong, on the torus at n = 128 (Gouraud's diffuse error: no
    highlight is missed) and on ``square10`` at n = 32 (highlights inside
    squares whose corners all fail N·H > T: case 1's miss)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    cases = []
    for name, n, gain in (("torus", 128, 4), ("square10", 32, 1)):
        scene = _scene(name, size, n) if name == "torus" else builtin_scene(name, size)
        scene.lighting = dataclasses.replace(scene.lighting, shininess=n)
        renders = SceneRenders(scene)
        t = auto_threshold(scene.lighting)
        phong = renders.model("phong", t).buffers.rgb
        run = renders.model("htest", t)
        cases.append((name, n, gain, t, phong, run.buffers.rgb, run.phong_polygons,
                      len(renders.quantized)))
    fig, axes = plt.subplots(2, 3, figsize=(8, 5.6), dpi=110)
    titles = {"torus": "Gouraud's diffuse error (terminator, curvature); no highlight missed",
              "square10": "case 1 misses: highlights inside squares whose corners fail N·H > T"}
    for row, (name, n, gain, t, phong, htest, count, total) in zip(axes, cases):
        diff = np.abs(phong.astype(np.int64) - htest)
        images = (phong, htest, np.minimum(diff * gain, 255))
        labels = ("(a) Phong", f"(b) H-test, T = {t:.4f}: {count}/{total} Phong",
                  "(c) |a − b|" + (f" × {gain}" if gain != 1 else "") + f", max {diff.max()}")
        for ax, img, label in zip(row, images, labels):
            ax.imshow(img.astype(np.uint8), interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_xlabel(label, fontsize=7)
        row[0].set_title(f"{name}, n = {n}: {titles[name]}", fontsize=8, loc="left")
    fig.tight_layout()
    fig.savefig(path, format="png")
    plt.close(fig)
