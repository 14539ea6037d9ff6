"""Image quality of the fixed-point model against the float64 ideal, and the
H-test's trade-off between Phong polygons and quality.

Every figure is measured when asked: each scene is rendered by the model
(:func:`hshade.model.shader.shade`) and by the ideal renderer
(:func:`hshade.model.ideal.render_ideal`) from the same geometry, and
compared over the pixels either covers.
"""

import dataclasses

import numpy as np

from .host import quantize
from .ideal import psnr, render_ideal
from .light import LightSetup
from .scene import auto_threshold, builtin_scene
from .shader import ShaderParams, frame_commands, shade
from .vertex import MODE_NAMES


__all__ = ["QUALITY_SCENES", "SHININESS", "render_pair", "scene_quality", "threshold_sweep",
           "quality_report", "plot_sweeps"]

#: Two of the built-in scenes and one more trimesh primitive.
QUALITY_SCENES = ("sphere", "torus", "capsule")
SHININESS = (8, 32, 128)
MODES = {name: number for number, name in MODE_NAMES.items()}


def _scene(name, size, shininess):
    if name == "capsule":
        import trimesh
        from .scene import _mesh_scene, Lighting
        from .host import Camera
        scene = _mesh_scene("capsule", trimesh.creation.capsule(radius=0.5, height=1.0,
                                                                count=[24, 12]),
                            size, Lighting(), Camera(azimuth=30, elevation=60, fill=0.9))
    else:
        scene = builtin_scene(name, size)
    scene.lighting = dataclasses.replace(scene.lighting, shininess=shininess)
    return scene


def render_pair(scene, mode, *, threshold, normalize=True):
    """The model's image and the ideal's, the pixels either covers, and the
    Phong polygon counts of each."""
    setup = LightSetup.from_lighting(scene.lighting, threshold=threshold)
    quantized = quantize(scene.geometry)
    run = shade(frame_commands(quantized, MODES[mode], setup),
                ShaderParams(width=scene.size, height=scene.size, normalize=normalize))
    ideal, covered, ideal_phong = render_ideal(scene, quantized, mode, threshold=threshold)
    model = run.buffers.rgb.astype(np.float64)
    mask = covered | (run.buffers.depth < run.buffers.cfg.clear_depth)
    return model, ideal, mask, run.phong_polygons, ideal_phong, len(quantized)


def _figures(a, b, mask):
    return {"psnr_db": round(psnr(a, b, mask), 2),
            "max_err_lsb": round(float(np.abs(a - b)[mask].max()), 2)}


def scene_quality(name, size, shininess, *, normalize=True):
    """Every mode against the ideal; the H-test also against all-Phong."""
    scene = _scene(name, size, shininess)
    threshold = auto_threshold(scene.lighting)
    out = {}
    images = {}
    for mode in MODES:
        model, ideal, mask, phong, _, count = render_pair(scene, mode, threshold=threshold,
                                                          normalize=normalize)
        images[mode] = (model, ideal, mask)
        out[mode] = _figures(model, ideal, mask)
        if mode == "htest":
            out[mode]["phong_fraction"] = round(phong / count, 4)
            out[mode]["threshold"] = round(threshold, 4)
    ph_model, ph_ideal, ph_mask = images["phong"]
    ht_model, _, ht_mask = images["htest"]
    out["htest"]["psnr_vs_phong_db"] = round(psnr(ht_model, ph_model, ht_mask | ph_mask), 2)
    out["htest"]["psnr_vs_ideal_phong_db"] = round(psnr(ht_model, ph_ideal, ht_mask | ph_mask), 2)
    return out


def threshold_sweep(name, size, shininess, thresholds=None):
    """Phong fraction and PSNR against the fixed-point all-Phong image, for T
    from 0 to 1."""
    scene = _scene(name, size, shininess)
    thresholds = np.linspace(0.0, 1.0, 21) if thresholds is None else thresholds
    phong_model, _, phong_mask, *_ = render_pair(scene, "phong", threshold=0.0)
    rows = []
    for t in thresholds:
        model, _, mask, phong, _, count = render_pair(scene, "htest", threshold=float(t))
        rows.append({"threshold": round(float(t), 4), "phong_fraction": round(phong / count, 4),
                     "psnr_vs_phong_db": round(psnr(model, phong_model, mask | phong_mask), 2)})
    return rows


def quality_report(size=64, scenes=QUALITY_SCENES, shininess=SHININESS):
    """The figures of ``hshade quality --json``."""
    report = {"size": size, "scenes": {}, "normalize_off": {}, "sweeps": {}}
    for name in scenes:
        report["scenes"][name] = {str(n): scene_quality(name, size, n) for n in shininess}
        report["normalize_off"][name] = {
            str(n): {"phong": scene_quality(name, size, n, normalize=False)["phong"]}
            for n in shininess}
        report["sweeps"][name] = {str(n): threshold_sweep(name, size, n) for n in shininess}
    return report


def plot_sweeps(sweeps, path):
    """Phong fraction against PSNR (vs all-Phong), one line per scene and
    shininess, as a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
    for name, by_n in sweeps.items():
        for n, rows in by_n.items():
            rows = [r for r in rows if np.isfinite(r["psnr_vs_phong_db"])]
            ax.plot([r["phong_fraction"] for r in rows], [r["psnr_vs_phong_db"] for r in rows],
                    marker="o", markersize=3, label=f"{name}, n = {n}")
    ax.axvline(1 / 3, color="grey", linestyle=":", linewidth=1)
    ax.axhline(40, color="grey", linestyle=":", linewidth=1)
    ax.set_xlabel("fraction of polygons shaded Phong (T swept 0..1)")
    ax.set_ylabel("PSNR against all-Phong (dB)")
    ax.set_title("H-test: Phong polygons against quality")
    ax.legend(fontsize=7, ncol=3)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, format="png")
    plt.close(fig)
