"""The rotation test: how smoothly a slowly turning mesh renders at each
number of subpixel bits.

A scene's geometry is turned about the view axis (through the frame's
centre) in small steps, and every frame is rendered by the model
(:func:`~hshade.model.shader.shade_geometry`) from its triangles rounded to
S subpixel bits. With whole-pixel vertices (S = 0) a vertex moving by a
tenth of a pixel per frame stays put for several frames and then jumps a
pixel, and every edge through it with it: the covered pixels change in
bursts. With S bits it moves in steps of 2^-S pixel, and the coverage
follows the float geometry. The figures per S (:func:`rotation_figures`):

- ``max_count_step``: the largest change of the covered-pixel count
  between consecutive frames;
- ``max_count_err``: the largest difference, over the frames, between the
  covered-pixel count and that of the float geometry (the ideal renderer,
  :func:`~hshade.model.ideal.render_ideal` with ``geometry="float"``);
- ``max_step_err``: the largest difference between a step of the count
  and the float geometry's step between the same frames (how far the
  change from frame to frame is from the smooth one);
- ``min_psnr_db``: the lowest PSNR between consecutive frames, over the
  pixels either covers (``None`` if every pair is equal);
- ``unchanged_pairs``: the consecutive frames that are equal, pixel for
  pixel.

The turn is exact for the lighting too: projection is orthographic and the
light is fixed in view space, so turning about the view axis turns the
screen positions and the view-space normals and leaves the depths as they
are.
"""

import dataclasses
import math

import numpy as np

from ..formats import MODE_NUMBERS
from .host import Geometry, check_subpixel_bits
from .ideal import psnr, render_ideal
from .light import LightSetup
from .scene import auto_threshold, get_scene
from ..formats import ShaderConfig
from .shader import shade_geometry


__all__ = ["ROTATION_BITS", "ROTATION_SIZE", "ROTATION_FRAMES", "ROTATION_STEP",
           "turned", "RotationRun", "rotation_runs", "rotation_figures", "rotation_report",
           "edge_crop"]

#: The subpixel bits measured by default.
ROTATION_BITS = (0, 2, 4, 8)
#: The frame side, the frames and the step between them (degrees).
ROTATION_SIZE = 128
ROTATION_FRAMES = 20
ROTATION_STEP = 0.1



def turned(geometry, degrees, centre):
    """``geometry`` (a :class:`~.host.Geometry`) turned by ``degrees``
    about the view axis through the screen point ``centre``, counter-
    clockwise as seen by the viewer.

    Screen y grows downwards, so a turn by a in view space (x right, y up)
    is (dx, dy) -> (dx cos a + dy sin a, -dx sin a + dy cos a) on screen."""
    a = math.radians(degrees)
    c, s = math.cos(a), math.sin(a)
    d = geometry.xy - np.asarray(centre, np.float64)
    xy = np.stack([d[..., 0] * c + d[..., 1] * s, -d[..., 0] * s + d[..., 1] * c],
                  axis=-1) + centre
    view = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return Geometry(xy=xy, depth=geometry.depth, normals=geometry.normals @ view.T,
                    face=geometry.face @ view.T)


@dataclasses.dataclass
class RotationRun:
    """The frames of one turning scene: per frame the image (uint8, (H, W,
    3)) and the covered pixels, at ``subpixel_bits`` (``None``: the ideal
    renderer's, of the float geometry)."""
    subpixel_bits: int
    images: list
    covered: list

    @property
    def counts(self):
        return [int(c.sum()) for c in self.covered]


def _frames(scene, frames, step):
    """The scene turned by 0, step, 2 step, ... degrees, one per frame."""
    centre = (scene.width / 2, scene.height / 2)
    for k in range(frames):
        yield dataclasses.replace(scene, geometry=turned(scene.geometry, k * step, centre))


def rotation_runs(scene, bits=ROTATION_BITS, *, frames=ROTATION_FRAMES, step=ROTATION_STEP,
                  mode="phong", ideal=True):
    """The model's :class:`RotationRun` of ``scene`` (a square
    :class:`~.scene.Scene`) for each of ``bits``, and (``ideal``) the ideal
    renderer's of the float geometry, last."""
    threshold = auto_threshold(scene.lighting)
    setup = LightSetup.from_lighting(scene.lighting, threshold=threshold)
    runs = []
    for b in bits:
        run = RotationRun(check_subpixel_bits(b), [], [])
        for frame in _frames(dataclasses.replace(scene, subpixel_bits=b), frames, step):
            shaded = shade_geometry(frame.quantize(), MODE_NUMBERS[mode], setup,
                                    ShaderConfig.of(frame))
            run.images.append(np.asarray(shaded.buffers.rgb, np.uint8))
            run.covered.append(shaded.buffers.depth < shaded.buffers.cfg.clear_depth)
        runs.append(run)
    if ideal:
        run = RotationRun(None, [], [])
        for frame in _frames(scene, frames, step):
            rgb, covered, _ = render_ideal(frame, frame.quantize(), mode, threshold=threshold,
                                           geometry="float")
            run.images.append(np.clip(np.floor(rgb + 0.5), 0, 255).astype(np.uint8))
            run.covered.append(covered)
        runs.append(run)
    return runs


def rotation_figures(run, reference=None):
    """The figures of one run (see the module's doc); ``max_count_err`` and
    ``max_step_err`` against the counts of ``reference`` (a run of the same frames), if
    given."""
    counts = np.array(run.counts)
    pairs = [psnr(a, b, ca | cb) for a, b, ca, cb in zip(run.images, run.images[1:],
                                                          run.covered, run.covered[1:])]
    finite = [p for p in pairs if math.isfinite(p)]
    figures = {"subpixel_bits": run.subpixel_bits,
               "max_count_step": int(np.abs(np.diff(counts)).max()) if len(counts) > 1 else 0,
               "min_psnr_db": round(min(finite), 2) if finite else None,
               "unchanged_pairs": len(pairs) - len(finite),
               "counts": counts.tolist()}
    if reference is not None:
        ideal = np.array(reference.counts)
        figures["max_count_err"] = int(np.abs(counts - ideal).max())
        figures["max_step_err"] = (int(np.abs(np.diff(counts) - np.diff(ideal)).max())
                                   if len(counts) > 1 else 0)
    return figures


def rotation_report(scene_spec="torus", *, size=ROTATION_SIZE, bits=ROTATION_BITS,
                    frames=ROTATION_FRAMES, step=ROTATION_STEP, mode="phong", runs=None):
    """The figures of ``hshade rotation --json``: per subpixel bits, then
    the float geometry's (``"float"``). ``runs``, if given, are the
    :func:`rotation_runs` to measure (their last the ideal's)."""
    scene = get_scene(scene_spec, size)
    if runs is None:
        runs = rotation_runs(scene, bits, frames=frames, step=step, mode=mode)
    reference = runs[-1]
    rows = {str(run.subpixel_bits): rotation_figures(run, reference) for run in runs[:-1]}
    rows["float"] = rotation_figures(reference)
    return {"scene": scene.name, "size": size, "mode": mode, "frames": frames,
            "step_deg": step, "axis": "view", "runs": rows}


def edge_crop(covered, side):
    """A ``side`` x ``side`` window (y0, x0) on the outline of ``covered``
    (H, W): centred on the last covered pixel on the way from the frame's
    centre to its top-right corner, where a turn about the centre moves the
    outline across itself."""
    height, width = covered.shape
    steps = max(height, width)
    ys = np.round(np.linspace(height / 2, 0, steps)).astype(int).clip(0, height - 1)
    xs = np.round(np.linspace(width / 2, width - 1, steps)).astype(int).clip(0, width - 1)
    hit = np.flatnonzero(covered[ys, xs])
    k = hit[-1] if len(hit) else 0
    y0 = int(np.clip(ys[k] - side // 2, 0, max(height - side, 0)))
    x0 = int(np.clip(xs[k] - side // 2, 0, max(width - side, 0)))
    return y0, x0
