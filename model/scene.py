"""Scenes: the built-in ones and user scene files (JSON or TOML).

A :class:`Scene` is float64 screen-space geometry (:class:`~.host.Geometry`)
plus the lighting of Eq. 1 with the light colour folded into the material:
``ambient = Ia·ka``, ``diffuse = Il·kd``, ``specular = Il·ks`` per channel.
Bad scene files raise :class:`SceneError` with one line naming the file, the
field and the value.
"""

import json
import math
import os
import reprlib
from dataclasses import dataclass, replace

import numpy as np

from ..formats import MAX_VIEWPORT, largest_frame_side, screen_format
from .host import (Camera, Geometry, check_subpixel_bits, cull_back_faces, normal_spread,
                   project, quantize)


__all__ = ["Lighting", "Scene", "SceneError", "BUILTIN_SCENES", "builtin_scene", "load_scene",
           "get_scene", "mesh_scene", "auto_threshold", "spread_threshold", "mode_threshold",
           "check_size", "check_frame", "check_reach", "frame_shape", "MIN_SIZE", "MAX_FRAME",
           "MAX_VIEWPORT", "MAX_SUBDIVISIONS"]

#: The smallest side of a frame a scene is built for.
MIN_SIZE = 1
#: The largest side of a frame: its pixels are numbered as a viewport's
#: (the tile origin and the module's coordinates are frame pixels), and the
#: whole frame in one viewport is the model's reference for a tiled one.
MAX_FRAME = MAX_VIEWPORT


class SceneError(ValueError):
    """A scene that cannot be built: one line, naming the problem."""


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


@dataclass(frozen=True)
class Lighting:
    """One directional light and a viewer at infinity (view space), and a
    material. Colours are per channel in [0, 1]."""
    light: tuple = (0.35, 0.45, 0.82)       # towards the light
    viewer: tuple = (0.0, 0.0, 1.0)         # towards the viewer
    ambient: tuple = (0.08, 0.06, 0.05)     # Ia * ka
    diffuse: tuple = (0.70, 0.45, 0.30)     # Il * kd
    specular: tuple = (0.60, 0.60, 0.60)    # Il * ks
    shininess: int = 32                     # n
    threshold: float = None                 # H-test T; None: derived from the material

    @property
    def L(self):
        return _unit(self.light)

    @property
    def H(self):
        return _unit(_unit(self.light) + _unit(self.viewer))


def frame_shape(size):
    """``(width, height)`` of a frame given as ``N`` (N x N) or a pair
    ``(width, height)``; not range-checked (:func:`check_frame` is)."""
    if isinstance(size, (tuple, list)) and len(size) == 2:
        return tuple(size)
    return size, size


def _shown_shape(size):
    width, height = frame_shape(size)
    return f"{width} x {height}"


@dataclass(init=False)
class Scene:
    """Screen-space geometry and a lighting, built for a frame of
    ``width`` x ``height`` pixels.

    ``Scene(name, size, geometry, lighting=None, subpixel_bits=0)``:
    ``size`` is ``N`` for N x N or ``(width, height)``; ``width=`` and
    ``height=`` may be given instead (as :func:`dataclasses.replace` does).
    :attr:`size` is the side of a square scene. ``subpixel_bits`` is the
    fractional bits of the vertex positions the scene is sent with (0..
    :data:`~hshade.formats.MAX_SUBPIXEL_BITS`, the module's parameter):
    :meth:`quantize` rounds its geometry to them."""
    name: str
    width: int
    height: int
    geometry: Geometry
    lighting: Lighting
    subpixel_bits: int = 0

    def __init__(self, name, size=None, geometry=None, lighting=None, *, width=None,
                 height=None, subpixel_bits=0):
        if (size is None) == (width is None and height is None):
            raise TypeError("a Scene takes its size or its width and height, not both or neither")
        self.name = name
        self.width, self.height = frame_shape(size) if size is not None else (width, height)
        self.geometry = geometry
        self.lighting = lighting if lighting is not None else Lighting()
        try:
            self.subpixel_bits = check_subpixel_bits(subpixel_bits)
        except (TypeError, ValueError) as exc:
            raise SceneError(f"scene {name!r}: {exc}") from None

    def quantize(self):
        """The scene's triangles as the hardware takes them
        (:func:`~.host.quantize` to its :attr:`subpixel_bits`); a
        :class:`SceneError` if a pixel of the frame is out of the vertices'
        reach (:func:`check_reach`)."""
        check_reach(self.width, self.height, self.subpixel_bits)
        return quantize(self.geometry, self.subpixel_bits)

    @property
    def size(self):
        """The side of a square scene (a non-square one has no single size)."""
        if self.width != self.height:
            raise AttributeError(f"scene {self.name!r} is {self.width} x {self.height}, not "
                                 f"square: use its width and height")
        return self.width


def auto_threshold(lighting, lsb=1.0):
    """The H-test threshold T derived from the material: the N.H below which
    the largest channel's specular term, specular_c * (N.H)^n, is under
    ``lsb`` 8-bit LSB, T = (lsb / (255 * max_c specular_c))^(1/n). A polygon
    whose vertices all fail N.H > T loses at most about that much specular
    at its vertices by going Gouraud. (0 when there is no specular term to
    lose.)"""
    peak = max(lighting.specular) * 255.0
    if peak <= lsb:
        return 0.0
    return float((lsb / peak) ** (1.0 / lighting.shininess))


def spread_threshold(normals):
    """The adaptive test's T for a frame of raw vertex ``normals`` (T, 3, 3):
    cos of the largest :func:`~.host.normal_spread` of its triangles (1 for
    none, 0 for a spread past 90 degrees). A polygon whose normals enclose H, so holding the highlight's
    peak, has a vertex within that angle of H and so N.H above T; the
    centroid pass sees the smoother error (docs/quality.md, "The adaptive
    test")."""
    spread = normal_spread(normals)
    widest = float(spread.max()) if len(spread) else 0.0
    return max(0.0, math.cos(widest))


def mode_threshold(lighting, mode, normals=None):
    """The threshold T the host sets for a frame in ``mode`` (a name): the
    lighting's own, if it has one; else :func:`auto_threshold` at one LSB,
    and for the adaptive test :func:`spread_threshold` of the frame's raw
    vertex ``normals`` (T, 3, 3), which it then needs."""
    if lighting.threshold is not None:
        return lighting.threshold
    if mode != "adaptive":
        return auto_threshold(lighting)
    if normals is None:
        raise ValueError("the adaptive test's threshold is derived from the frame's normals; "
                         "pass normals (or set the lighting's threshold)")
    return spread_threshold(normals)


# -- built-in scenes --------------------------------------------------------

def _tilted_normals(h, tilt, count):
    """``count`` unit normals at angle ``tilt`` (radians) from ``h``, spread
    around it."""
    h = _unit(h)
    a = _unit(np.cross(h, [0.0, 1.0, 0.0]))
    b = np.cross(h, a)
    angles = np.arange(count) * 2 * np.pi / count + 0.4
    return np.array([_unit(np.cos(tilt) * h + np.sin(tilt) * (np.cos(t) * a + np.sin(t) * b))
                     for t in angles])


def _square_triangles(x0, y0, side):
    """An axis-aligned square as two triangles, vertex indices into its
    corners (top-left, top-right, bottom-right, bottom-left)."""
    corners = np.array([[x0, y0], [x0 + side, y0], [x0 + side, y0 + side], [x0, y0 + side]],
                       dtype=np.float64)
    return corners, [(0, 1, 2), (0, 2, 3)]


def scene_square10(size=64, lighting=None):
    """16 10x10-pixel squares, two triangles each (the paper's 10x10
    polygons), each centred in its cell of a 4 x 4 grid over the frame
    (``size``: N or (width, height); the squares do not overlap from 40
    pixels a side). The squares' vertex normals lean away from H by a
    different angle each, so some carry a highlight and some do not."""
    lighting = lighting or Lighting()
    width, height = frame_shape(size)
    pitch_x, pitch_y = width / 4, height / 4
    xy, depth, normals, face = [], [], [], []
    for k in range(16):
        row, col = divmod(k, 4)
        x0 = math.floor(col * pitch_x + (pitch_x - 10) / 2)
        y0 = math.floor(row * pitch_y + (pitch_y - 10) / 2)
        corners, tris = _square_triangles(x0, y0, 10)
        corner_normals = _tilted_normals(lighting.H, np.radians(2 + 5 * k), 4)
        for tri in tris:
            xy.append(corners[list(tri)])
            depth.append(np.full(3, 0.25 + 0.03 * k))
            normals.append(corner_normals[list(tri)])
            face.append(_unit(corner_normals[list(tri)].sum(axis=0)))
    return Scene("square10", size, Geometry(np.array(xy), np.array(depth), np.array(normals),
                                            np.array(face)), lighting)


def scene_fill(size=64, lighting=None):
    """One triangle covering half of the frame (``size``: N or (width,
    height)), its right angle at the top-left corner, with a highlight."""
    lighting = lighting or Lighting()
    width, height = frame_shape(size)
    xy = np.array([[[0.0, 0.0], [width, 0.0], [0.0, height]]], dtype=np.float64)
    n = _tilted_normals(lighting.H, np.radians(25), 3)
    return Scene("fill", size, Geometry(xy, np.array([[0.1, 0.5, 0.9]]), n[None],
                                        _unit(n.sum(axis=0))[None]), lighting)


def _mesh_scene(name, mesh, size, lighting, camera=Camera(), spin=0.0):
    # turned by the camera, before culling: the faces culled at one angle show at another
    camera = replace(camera, azimuth=camera.azimuth + spin)
    geometry = cull_back_faces(project(mesh, camera, size))
    return Scene(name, size, geometry, lighting or Lighting())


def mesh_scene(mesh, size=64, *, name="mesh", lighting=None, camera=None):
    """A :class:`Scene` of a trimesh mesh: projected by ``camera`` (a
    :class:`~.host.Camera`, default ``Camera()``) onto a frame of ``size``
    (N for N x N, or (width, height); :func:`~.host.project`), its back
    faces culled, lit by ``lighting`` (default ``Lighting()``). Raises
    :class:`SceneError` for a size the host cannot render or a mesh that
    cannot be projected."""
    if not hasattr(mesh, "faces") or len(mesh.faces) == 0:
        raise SceneError(f"mesh {name!r} has no triangles")
    problem = _mesh_problem(mesh)
    if problem:
        raise SceneError(f"mesh {name!r} {problem}")
    return _mesh_scene(name, mesh, check_frame(size), lighting, camera or Camera())


def scene_sphere(size=64, lighting=None, spin=0.0):
    import trimesh
    return _mesh_scene("sphere", trimesh.creation.icosphere(subdivisions=2), size, lighting,
                       spin=spin)


def scene_torus(size=64, lighting=None, spin=0.0):
    import trimesh
    mesh = trimesh.creation.torus(major_radius=1.0, minor_radius=0.4,
                                  major_sections=24, minor_sections=12)
    return _mesh_scene("torus", mesh, size, lighting, Camera(azimuth=20, elevation=50), spin)


def scene_cube(size=64, lighting=None, spin=0.0):
    """A cube: flat faces, meant for flat shading (its vertex normals are
    the averages trimesh gives)."""
    import trimesh
    return _mesh_scene("cube", trimesh.creation.box(), size, lighting,
                       Camera(azimuth=35, elevation=25, fill=0.8), spin)


BUILTIN_SCENES = {
    "square10": scene_square10,
    "fill": scene_fill,
    "sphere": scene_sphere,
    "torus": scene_torus,
    "cube": scene_cube,
}


def _is_int(value):
    return not isinstance(value, bool) and isinstance(value, (int, np.integer))


def check_size(size):
    """``size``, a square frame's side, if the host can render it."""
    if not _is_int(size):
        raise SceneError(f"size must be an integer, not {size!r}")
    if not MIN_SIZE <= size <= MAX_FRAME:
        raise SceneError(f"size {size} is outside {MIN_SIZE}..{MAX_FRAME}, the frame sides the "
                         f"host can render")
    return int(size)


def check_reach(width, height, subpixel_bits):
    """A one-line :class:`SceneError` if a ``width`` x ``height`` frame has
    a pixel that no triangle can cover with ``subpixel_bits`` fractional
    bits (:func:`~hshade.formats.largest_frame_side`): its last column or
    row would stay the clear colour whatever the scene."""
    side = largest_frame_side(subpixel_bits)
    if max(width, height) > side:
        raise SceneError(
            f"size {width} x {height} with subpixel_bits {subpixel_bits}: a vertex reaches no "
            f"further than {screen_format(subpixel_bits).raw_max / (1 << subpixel_bits):g}, short of pixel {side}'s "
            f"centre, so a side may be at most {side} (2048 needs subpixel_bits 2 or more)")


def check_frame(size):
    """``(width, height)`` of ``size`` (N for N x N, or a pair), if the
    host can render that frame: each side MIN_SIZE..MAX_FRAME."""
    if _is_int(size):
        side = check_size(size)
        return side, side
    if not (isinstance(size, (tuple, list)) and len(size) == 2 and all(map(_is_int, size))):
        raise SceneError(f"size must be an integer or a pair of integers (width, height), "
                         f"not {size!r}")
    width, height = (int(v) for v in size)
    if not (MIN_SIZE <= width <= MAX_FRAME and MIN_SIZE <= height <= MAX_FRAME):
        raise SceneError(f"size {width} x {height} is outside {MIN_SIZE}..{MAX_FRAME} a side, "
                         f"the frames the host can render")
    return width, height


def builtin_scene(name, size=64, lighting=None, *, spin=0.0):
    """A built-in scene; a mesh scene turned ``spin`` degrees more (:func:`get_scene`)."""
    if name not in BUILTIN_SCENES:
        raise SceneError(f"unknown scene {name!r}; built-in scenes: {', '.join(BUILTIN_SCENES)}, "
                         f"or a .json/.toml scene file")
    if spin and name in ("square10", "fill"):
        raise SceneError(f"scene {name!r} is flat, on the screen: only a mesh scene turns")
    make = BUILTIN_SCENES[name]
    return make(check_frame(size), lighting, spin) if spin else make(check_frame(size), lighting)


# -- scene files --------------------------------------------------------------

#: The most ``subdivisions`` of a scene file's icosphere: 20 * 4^6 = 81,920
#: triangles.
MAX_SUBDIVISIONS = 6

_PRIMITIVES = {
    "sphere": lambda tm, subdivisions=2: tm.creation.icosphere(subdivisions=subdivisions),
    "torus": lambda tm: tm.creation.torus(major_radius=1.0, minor_radius=0.4,
                                          major_sections=24, minor_sections=12),
    "cube": lambda tm: tm.creation.box(),
    "cylinder": lambda tm: tm.creation.cylinder(radius=0.6, height=1.5, sections=24),
    "capsule": lambda tm: tm.creation.capsule(radius=0.5, height=1.0),
}


_REPR = reprlib.Repr()
_REPR.maxstring = _REPR.maxother = 60


def _shown(value):
    """``value`` for a one-line message: shortened (a scene file can hold a
    long string or a deeply nested list) and with no line breaks."""
    return _REPR.repr(value)


def _name(text):
    """A key, path or message as it reads, unless it holds characters (a
    line break) that would not print on one line or is too long to read."""
    if isinstance(text, str) and text.isprintable() and len(text) <= 80:
        return text
    return _shown(text)


def _is_number(value):
    return not isinstance(value, bool) and isinstance(value, (int, float))


class _Fields:
    """Reads one table of a scene file, naming ``file: table.key`` in errors."""
    def __init__(self, path, table, data):
        self.path, self.table = path, table
        if not isinstance(data, dict):
            self.fail(None, f"must be a table, not {_shown(data)}")
        self.data = data

    def fail(self, key, message):
        if key is None:
            where = self.table or "the top level"
        else:
            name = _name(key) if key != "" else "''"
            where = f"{self.table}.{name}" if self.table else name
        raise SceneError(f"{self.path}: {where} {message}")

    def known(self, keys):
        for key in self.data:
            if key not in keys:
                self.fail(key, f"is not a known field (known: {', '.join(keys)})")

    def number(self, key, default, lo, hi):
        value = self.data.get(key, default)
        # (a NaN fails the comparison too: JSON's reader accepts NaN and Infinity)
        if not _is_number(value) or not lo <= value <= hi:
            self.fail(key, f"must be a number from {lo} to {hi}, not {_shown(value)}")
        return float(value)

    def integer(self, key, default, lo, hi):
        value = self.data.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            self.fail(key, f"must be an integer from {lo} to {hi}, not {_shown(value)}")
        return value

    def frame(self, key, default, lo, hi):
        """A frame's size: an integer N (N x N) or a pair [width, height]."""
        value = self.data.get(key, default)
        if isinstance(value, list) and len(value) == 2:
            if all(_is_int(v) and lo <= v <= hi for v in value):
                return tuple(value)
        elif _is_int(value) and lo <= value <= hi:
            return value
        self.fail(key, f"must be an integer from {lo} to {hi} or a pair [width, height] of "
                       f"them, not {_shown(value)}")

    def vector(self, key, default, lo, hi):
        value = self.data.get(key, default)
        if (not isinstance(value, (list, tuple)) or len(value) != 3
                or any(not _is_number(v) or not lo <= v <= hi for v in value)):
            self.fail(key, f"must be three numbers from {lo} to {hi}, not {_shown(value)}")
        return tuple(float(v) for v in value)

    def direction(self, key, default, toward):
        """A direction to normalize, as :class:`Lighting` will: its length
        must be a positive float64 (``[1e-200, 1e-200, 0]`` is not zero,
        but its squared length underflows to 0), and ``toward`` plus it
        normalized must be too (the half vector of L and V)."""
        value = self.vector(key, default, -1e6, 1e6)
        if not any(value):
            self.fail(key, "must not be the zero vector")
        norm = np.linalg.norm(value)
        if not (math.isfinite(norm) and norm > 0):
            self.fail(key, f"is too short to normalize in float64: {_shown(list(value))}")
        if not np.linalg.norm(np.asarray(value) / norm + np.asarray(toward)) > 0:
            self.fail(key, f"must not point straight away from the viewer (who is towards "
                           f"{_shown(list(toward))}): the half vector L + V would be zero; "
                           f"not {_shown(list(value))}")
        return value


#: The largest mesh coordinate accepted: beyond any model's units, and far
#: from where float64 squares (the projection's radius) overflow.
MAX_COORDINATE = 1e12
#: The smallest extent (the bounding box's longest side) a mesh may have,
#: relative to max(1, its largest coordinate): so that its size and shape
#: survive the float64 arithmetic of the projection (1e-9 keeps seven of
#: the sixteen digits).
MIN_EXTENT = 1e-9


def _mesh_problem(mesh):
    """Why ``mesh`` cannot be projected, or None: coordinates that are not
    finite or absurdly large, or a mesh with no extent to scale to the
    viewport."""
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    if not np.all(np.isfinite(vertices)):
        return "has a vertex coordinate that is not a finite number"
    largest = float(np.abs(vertices).max())
    if largest > MAX_COORDINATE:
        return f"has a coordinate of {largest:g}; at most {MAX_COORDINATE:g} is accepted"
    extent = float((vertices.max(axis=0) - vertices.min(axis=0)).max())
    if extent == 0:
        return "has all its vertices at one point"
    if extent < MIN_EXTENT * max(1.0, largest):
        return (f"is too small for its distance from the origin: it spans {extent:g} "
                f"at coordinates up to {largest:g}")
    return None


def _read_file(path):
    ext = os.path.splitext(path)[1].lower()
    try:
        with open(path, "rb") as f:
            raw = f.read()
    except OSError as exc:
        raise SceneError(f"cannot read scene file {path}: {exc.strerror}") from None
    try:
        if ext == ".json":
            return json.loads(raw)
        if ext == ".toml":
            import tomllib
            return tomllib.loads(raw.decode())
    except (ValueError, UnicodeDecodeError) as exc:
        first = (str(exc).splitlines() or [type(exc).__name__])[0]
        raise SceneError(f"{path}: not valid {ext[1:].upper()}: {first}") from None
    except RecursionError:
        # both readers recurse once per level of nesting
        raise SceneError(f"{path}: nested too deeply to read") from None
    raise SceneError(f"{path}: a scene file must end in .json or .toml")


def _mesh_file(top, path):
    """The mesh that the ``mesh`` field names, read and checked."""
    import trimesh
    mesh_path = top.data["mesh"]
    if not isinstance(mesh_path, str):
        top.fail("mesh", f"must be a path, not {_shown(mesh_path)}")
    full = os.path.join(os.path.dirname(os.path.abspath(path)), mesh_path)
    if not os.path.isfile(full):
        top.fail("mesh", f"file not found: {_name(mesh_path)}")
    try:
        # trimesh's own arithmetic on a bad file may overflow: what it
        # returns is checked below, so its floating-point faults are not ours
        with np.errstate(all="ignore"):
            mesh = trimesh.load(full, force="mesh")
    except Exception as exc:       # trimesh raises many kinds on a bad file
        reason = (str(exc).splitlines() or [""])[0]
        top.fail("mesh", f"cannot be read as a mesh ({type(exc).__name__}: {_name(reason)})")
    if not hasattr(mesh, "faces") or len(mesh.faces) == 0:
        top.fail("mesh", f"has no triangles: {_name(mesh_path)}")
    problem = _mesh_problem(mesh)
    if problem:
        top.fail("mesh", f"{_name(mesh_path)} {problem}")
    return mesh


def _primitive(top):
    import trimesh
    name = top.data["primitive"]
    if not isinstance(name, str) or name not in _PRIMITIVES:
        top.fail("primitive", f"must be one of {', '.join(_PRIMITIVES)}, not {_shown(name)}")
    if "subdivisions" not in top.data:
        return _PRIMITIVES[name](trimesh)
    if name != "sphere":
        top.fail("subdivisions", f"goes with primitive = \"sphere\" (an icosphere), not {name}")
    return _PRIMITIVES[name](trimesh, top.integer("subdivisions", 2, 0, MAX_SUBDIVISIONS))


def _camera(path, data):
    cam = _Fields(path, "camera", data)
    cam.known(["azimuth", "elevation", "fill"])
    return Camera(azimuth=cam.number("azimuth", 30.0, -360, 360),
                  elevation=cam.number("elevation", 20.0, -90, 90),
                  fill=cam.number("fill", 0.9, 0.05, 4.0))


def _lighting(path, light, material):
    lit = _Fields(path, "light", light)
    lit.known(["direction", "color", "ambient"])
    mat = _Fields(path, "material", material)
    mat.known(["ambient", "diffuse", "specular", "shininess", "threshold"])
    color = np.array(lit.vector("color", (1.0, 1.0, 1.0), 0.0, 1.0))
    ambient_light = np.array(lit.vector("ambient", (0.1, 0.1, 0.1), 0.0, 1.0))
    threshold = mat.data.get("threshold")
    if threshold is not None:
        threshold = mat.number("threshold", None, 0.0, 1.0)
    return Lighting(
        light=lit.direction("direction", Lighting.light, Lighting.viewer),
        ambient=tuple(ambient_light * mat.vector("ambient", (0.8, 0.6, 0.5), 0.0, 1.0)),
        diffuse=tuple(color * mat.vector("diffuse", (0.7, 0.45, 0.3), 0.0, 1.0)),
        specular=tuple(color * mat.vector("specular", (0.6, 0.6, 0.6), 0.0, 1.0)),
        shininess=mat.integer("shininess", 32, 1, 128),
        threshold=threshold)


def load_scene(path, size=None, *, spin=0.0):
    """Build a scene from a JSON or TOML file.

    Fields: ``mesh`` (a path to OBJ/PLY/STL, relative to the scene file) or
    ``primitive`` (sphere, torus, cube, cylinder, capsule) and for the
    sphere ``subdivisions`` (0 to 6, default 2: 320 triangles); ``size`` (N for
    N x N, or [width, height]); ``[camera]`` azimuth, elevation, fill; ``[light]``
    direction, color, ambient; ``[material]`` ambient, diffuse, specular (ka, kd,
    ks), shininess, threshold. ``size``, if given, replaces the file's (which is
    checked all the same, so that a file is good or bad whatever the caller
    asks); ``spin`` as :func:`get_scene` takes it."""
    top = _Fields(path, "", _read_file(path))
    top.known(["mesh", "primitive", "subdivisions", "size", "camera", "light", "material"])
    if ("mesh" in top.data) == ("primitive" in top.data):
        top.fail("mesh", "or primitive: give exactly one")
    if "mesh" in top.data and "subdivisions" in top.data:
        top.fail("subdivisions", "goes with primitive = \"sphere\", not with a mesh file")
    file_size = top.frame("size", 64, MIN_SIZE, MAX_FRAME)
    size = check_frame(file_size if size is None else size)
    camera = _camera(path, top.data.get("camera", {}))
    lighting = _lighting(path, top.data.get("light", {}), top.data.get("material", {}))
    mesh = _mesh_file(top, path) if "mesh" in top.data else _primitive(top)
    name = os.path.splitext(os.path.basename(path))[0]
    return _mesh_scene(name, mesh, size, lighting, camera, spin)


def get_scene(spec, size=None, *, spin=0.0):
    """A built-in scene by name, a scene file by path (a string or an ``os.PathLike``), or
    a :class:`Scene` itself. ``size`` is N for N x N or (width, height). A Scene is built
    for its frame: a ``size`` other than its own raises ``ValueError``. ``spin`` (degrees,
    added to the camera's azimuth) turns a mesh scene about its vertical axis."""
    if isinstance(spec, Scene):
        if size is not None and frame_shape(size) != (spec.width, spec.height):
            shown = size if _is_int(size) else _shown_shape(size)
            raise ValueError(f"scene {spec.name!r} is built for {spec.width} x {spec.height}, "
                             f"not size {shown}; build it again for that frame")
        if spin:
            raise ValueError(f"scene {spec.name!r} is projected: turn its mesh or file")
        return spec
    if isinstance(spec, os.PathLike):
        return load_scene(os.fspath(spec), size, spin=spin)
    if not isinstance(spec, str):
        raise TypeError(f"a scene is a name, a path or a Scene, not {spec!r}")
    if spec.lower().endswith((".json", ".toml")) or os.sep in spec:
        return load_scene(spec, size, spin=spin)
    return builtin_scene(spec, 64 if size is None else size, spin=spin)
