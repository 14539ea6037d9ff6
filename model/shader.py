"""Model of :mod:`hshade.hdl.shader`: a command stream to the fragments, the
frame and the counters, block by block (vertex stage, rasterizer, pixel
light unit, depth unit) with the RTL's integers."""

from dataclasses import dataclass, field

import numpy as np

from ..formats import (NORMAL, OP_CODES, POLY_ID_WIDTH, SCREEN, SCREEN_DEPTH, MODE_NAMES,
                       ShaderConfig, screen_format)
from .depth import DepthBuffers, depth_test, depth_test_arrays, frame_payloads
from .fast import TriangleArrays, rasterize_many
from .host import command_faces
from .light import LightSetup, light
from .raster import rasterize
from .vertex import vertex_stage


__all__ = ["OP_CONFIG", "OP_TRIANGLE", "OP_CLEAR", "OP_READ_OUT", "POLY_ID_WIDTH",
           "ShadeRun", "FragmentArrays", "shade", "shade_geometry",
           "check_triangle", "check_triangles", "check_modes", "triangle_command", "frame_commands"]

OP_CONFIG, OP_TRIANGLE, OP_CLEAR, OP_READ_OUT = (
    OP_CODES[name] for name in ("config", "triangle", "clear", "read_out"))


@dataclass(frozen=True)
class FragmentArrays:
    """The depth unit's output stream as arrays, one entry per fragment in
    stream order: ``x``, ``y``, ``z``, ``passed``, ``phong``, ``poly`` (n,)
    and ``rgb`` (n, 3), int64."""
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    rgb: np.ndarray
    passed: np.ndarray
    phong: np.ndarray
    poly: np.ndarray

    FIELDS = ("x", "y", "z", "rgb", "passed", "phong", "poly")

    def __len__(self):
        return len(self.x)

    @classmethod
    def concatenate(cls, parts):
        if not parts:
            empty = np.zeros(0, np.int64)
            return cls(empty, empty, empty, np.zeros((0, 3), np.int64), empty, empty, empty)
        return cls(*(np.concatenate([getattr(p, k) for p in parts]) for k in cls.FIELDS))

    def dicts(self):
        """The fragments as the ``frag`` stream's dicts."""
        cols = [getattr(self, k).tolist() for k in self.FIELDS]
        return [{"x": x, "y": y, "z": z, "rgb": c, "passed": p, "phong": ph, "poly": po}
                for x, y, z, c, p, ph, po in zip(*cols)]


@dataclass
class ShadeRun:
    """What the module produced: every fragment (:attr:`fragments`, dicts
    as the ``frag`` stream carries them, or :attr:`fragment_arrays`), the
    read-out frames, the buffers at the end, and per polygon its mode
    decision."""
    frames: list = field(default_factory=list)
    buffers: DepthBuffers = None
    phong: list = field(default_factory=list)      # per polygon, in order
    polygons: int = 0
    origin: tuple = (0, 0)                         # the tile's, from the last CLEAR
    _parts: list = field(default_factory=list, repr=False)
    _dicts: list = field(default=None, repr=False)

    def _add(self, part):
        self._parts.append(part)
        self._dicts = None

    @property
    def fragment_arrays(self):
        """Every fragment, as one :class:`FragmentArrays`."""
        if len(self._parts) != 1:
            self._parts[:] = [FragmentArrays.concatenate(self._parts)]
        return self._parts[0]

    @property
    def fragments(self):
        """Every fragment, as a list of dicts (made when first asked for)."""
        if self._dicts is None:
            self._dicts = self.fragment_arrays.dicts()
        return self._dicts

    @property
    def phong_polygons(self):
        return int(sum(self.phong))

    @property
    def written(self):
        return self.buffers.written


def _setup_of(body):
    c = body["config"]
    return LightSetup(light=tuple(c["light"]), half=tuple(c["half"]),
                      ambient=tuple(c["ambient"]), diffuse=tuple(c["diffuse"]),
                      specular=tuple(c["specular"]), exponent=c["exponent"],
                      threshold=c["threshold"])


def _clear_origin(body):
    """A CLEAR command's tile origin (x, y); (0, 0) if it carries none."""
    origin = (body or {}).get("clear") or {}
    return int(origin.get("x", 0)), int(origin.get("y", 0))


def _clears_behind(body):
    """Whether a READ_OUT command clears the buffers behind its read."""
    return bool(((body or {}).get("read_out") or {}).get("clear", 0))


def _shade_reference(tris, first_poly, setup, params, run):
    """The per-triangle reference of :func:`_shade_arrays` for a run of
    triangle commands: dicts through :func:`~.raster.rasterize` (set-up and
    walk one triangle at a time) and :func:`~.depth.depth_test`."""
    normals = np.array([[v["normal"] for v in t["v"]] for t in tris], np.int64)
    face = np.array([t["face"] for t in tris], np.int64)
    mode = np.array([t["mode"] for t in tris], np.int64)
    rgb, phong = vertex_stage(normals, face, mode, setup, params.vertex_light,
                              params.diffuse_limit)
    mask = (1 << POLY_ID_WIDTH) - 1
    raster_tris = []
    for k, t in enumerate(tris):
        attrs = normals[k] if phong[k] else rgb[k]
        poly = (first_poly + k) & mask
        raster_tris.append({
            "v": [{"x": v["x"], "y": v["y"], "z": v["z"], "attr": [int(a) for a in attrs[j]]}
                  for j, v in enumerate(t["v"])],
            "tag": int(phong[k]) | poly << 1})
    frags, _ = rasterize(raster_tris, params.raster, run.origin)
    is_phong = (frags[:, 6] & 1).astype(bool)
    colour = frags[:, 3:6].copy()
    if is_phong.any():
        lit, _ = light(frags[is_phong, 3:6], setup, params.pixel_light)
        colour[is_phong] = lit
    results = depth_test([{"x": f[0], "y": f[1], "z": f[2], "rgb": c}
                          for f, c in zip(frags, colour)], run.buffers)
    cols = {k: np.array([r[k] for r in results], np.int64) for k in ("x", "y", "z", "passed")}
    cols["x"] += run.origin[0]
    cols["y"] += run.origin[1]
    run._add(FragmentArrays(**cols, rgb=np.array([r["rgb"] for r in results],
                                                 np.int64).reshape(-1, 3),
                            phong=frags[:, 6] & 1, poly=frags[:, 6] >> 1))
    run.phong.extend(bool(p) for p in phong)


def _shade_arrays(xy, z, normals, face, mode, first_poly, setup, params, run):
    """Vertex stage, rasterizer, pixel light unit and depth unit for T
    triangles at once: ``xy`` (T, 3, 2), ``z`` (T, 3), ``normals`` (T, 3, 3),
    ``face`` (T, 3), ``mode`` (T,), raw integers in their formats.

    The fragments leave the rasterizer inside the viewport with every
    channel clamped to its vertices' range, and the light unit's colours are
    intensities, so they are in the depth unit's field ranges and go to
    :func:`~.depth.depth_test_arrays` without the per-fragment check of
    :func:`~.depth.depth_test`."""
    rgb, phong = vertex_stage(normals, face, mode, setup, params.vertex_light,
                              params.diffuse_limit)
    count = len(mode)
    poly = (first_poly + np.arange(count, dtype=np.int64)) & ((1 << POLY_ID_WIDTH) - 1)
    attrs = np.where(phong[:, None, None], normals, rgb)
    tris = TriangleArrays(xy=xy, chan=np.concatenate([z[:, :, None], attrs], axis=2),
                          tag=phong.astype(np.int64) | poly << 1)
    frags, _ = rasterize_many(tris, params.raster, run.origin)
    tag = frags[:, 6]
    is_phong = np.flatnonzero(tag & 1)
    colour = frags[:, 3:6]
    if len(is_phong) == len(tag):        # every fragment Phong: no gather, no scatter
        colour, _ = light(colour, setup, params.pixel_light)
    elif len(is_phong):
        lit, _ = light(colour[is_phong], setup, params.pixel_light)
        colour[is_phong] = lit
    x, y, z = frags[:, 0], frags[:, 1], frags[:, 2]
    passed = depth_test_arrays(x, y, z, colour, run.buffers).astype(np.int64)
    run._add(FragmentArrays(x=x + run.origin[0], y=y + run.origin[1], z=z, rgb=colour,
                            passed=passed, phong=tag & 1, poly=tag >> 1))
    run.phong.extend(phong.tolist())


def _triangle_fields(tris):
    """The fields of triangle commands as the arrays of :func:`_shade_arrays`."""
    rows = np.array([[(v["x"], v["y"], v["z"], *v["normal"]) for v in t["v"]] for t in tris],
                    np.int64).reshape(len(tris), 3, 6)
    face = np.array([t["face"] for t in tris], np.int64).reshape(len(tris), 3)
    mode = np.array([t["mode"] for t in tris], np.int64)
    return rows[:, :, :2], rows[:, :, 2], rows[:, :, 3:], face, mode


def shade(commands, params=None, *, reference=False):
    """Run ``commands`` (dicts ``{"op", "body"}`` as the ``cmd`` stream takes
    them) through the model of the shading module.

    ``params``: the module's :class:`ShaderConfig`, or a
    :class:`~hshade.model.scene.Scene` to take its viewport from (the
    commands do not carry one; without either, the module's default 64 x 64,
    which scissors a larger scene). Each run of triangle commands is shaded
    at once, as arrays (:mod:`.fast`); ``reference=True`` shades them one by
    one with the per-triangle model instead, the same integers (the tests
    compare the two)."""
    params = ShaderConfig.of(params)
    run = ShadeRun(buffers=DepthBuffers(params.depth))
    setup = None
    batch = []

    def flush():
        nonlocal batch
        if batch:
            if setup is None:
                raise ValueError("a triangle came before the first CONFIG command")
            if reference:
                _shade_reference(batch, run.polygons, setup, params, run)
            else:
                _shade_arrays(*_triangle_fields(batch), run.polygons, setup, params, run)
            run.polygons += len(batch)
            batch = []

    for cmd in commands:
        op = cmd["op"]
        if op == OP_TRIANGLE:
            batch.append(cmd["body"]["triangle"])
            continue
        flush()
        if op == OP_CONFIG:
            setup = _setup_of(cmd["body"])
        elif op == OP_CLEAR:
            run.buffers.clear()
            run.origin = _clear_origin(cmd.get("body"))
        elif op == OP_READ_OUT:
            run.frames.append(frame_payloads(run.buffers, run.origin))
            if _clears_behind(cmd.get("body")):
                run.buffers.clear()
        else:
            raise ValueError(f"unknown command op {op!r}")
    flush()
    return run


def shade_geometry(quantized, mode, setup, params=None, *, clear=False, read_out=False):
    """``shade(frame_commands(quantized, mode, setup, clear=clear,
    read_out=read_out), params)`` from the host's arrays, without a command
    per triangle: the same :class:`ShadeRun`. ``quantized`` is a
    :class:`~hshade.model.host.QuantizedGeometry`, ``mode`` a mode number or
    one per triangle; raises ``ValueError`` as :func:`frame_commands` does
    for a value outside its format."""
    params = ShaderConfig.of(params)
    xy, z, normals = (np.asarray(a, np.int64) for a in
                      (quantized.xy, quantized.z, quantized.normals))
    count = len(xy)
    modes = np.broadcast_to(np.asarray(mode, np.int64), (count,))
    xy, z, normals = xy.reshape(count, 3, 2), z.reshape(count, 3), normals.reshape(count, 3, 3)
    face = command_faces(quantized, modes)
    check_triangles(xy, z, normals, face, screen=_screen_of(quantized))
    run = ShadeRun(buffers=DepthBuffers(params.depth))
    if clear:
        run.buffers.clear()
    if count:
        _shade_arrays(xy, z, normals, face, modes, 0, setup, params, run)
        run.polygons = count
    if read_out:
        run.frames.append(frame_payloads(run.buffers))
    return run


def _screen_of(quantized):
    """The position format of host triangles (0 subpixel bits if they do
    not say)."""
    return screen_format(getattr(quantized, "subpixel_bits", 0))


def _check_range(where, name, value, fmt, what):
    if not fmt.raw_min <= value <= fmt.raw_max:
        raise ValueError(f"{where}: {name} = {value} is outside the {what} range "
                         f"{fmt.raw_min}..{fmt.raw_max}")


def check_triangle(xy, z, normals, face, *, index=None, screen=SCREEN):
    """Raise ``ValueError`` naming the triangle, the vertex, the field and the
    value if a raw vertex position, depth or normal does not fit its format
    (``screen``, :data:`~hshade.formats.SCREEN` for whole pixels or
    :func:`~hshade.formats.screen_format` of the module's subpixel bits;
    :data:`~hshade.formats.SCREEN_DEPTH`,
    :data:`~hshade.formats.NORMAL`): the command fields hold only those bits,
    and a value cut to them is another triangle, silently. (The host clips
    its triangles to fit, :func:`hshade.model.host.quantize`.)"""
    triangle = "triangle" if index is None else f"triangle {index}"
    for k in range(3):
        where = f"{triangle} vertex {k}"
        _check_range(where, "x", int(xy[k][0]), screen, "screen")
        _check_range(where, "y", int(xy[k][1]), screen, "screen")
        _check_range(where, "z", int(z[k]), SCREEN_DEPTH, "depth")
        for c, axis in enumerate("xyz"):
            _check_range(where, f"normal {axis}", int(normals[k][c]), NORMAL, "normal")
    for c, axis in enumerate("xyz"):
        _check_range(triangle, f"face normal {axis}", int(face[c]), NORMAL, "normal")


def check_triangles(xy, z, normals, face, *, screen=SCREEN):
    """:func:`check_triangle` of T triangles at once (arrays (T, 3, 2),
    (T, 3), (T, 3, 3), (T, 3)): the same message, for the first triangle
    with a value outside its format."""
    fits = ((xy >= screen.raw_min) & (xy <= screen.raw_max)).all(axis=(1, 2))
    fits &= ((z >= SCREEN_DEPTH.raw_min) & (z <= SCREEN_DEPTH.raw_max)).all(axis=1)
    fits &= ((normals >= NORMAL.raw_min) & (normals <= NORMAL.raw_max)).all(axis=(1, 2))
    fits &= ((face >= NORMAL.raw_min) & (face <= NORMAL.raw_max)).all(axis=1)
    if not fits.all():
        t = int(np.argmin(fits))
        check_triangle(xy[t], z[t], normals[t], face[t], index=t, screen=screen)


def _not_a_mode(triangle, mode):
    known = ", ".join(f"{number} ({name})" for number, name in MODE_NAMES.items())
    return ValueError(f"{triangle}: mode {mode} is not a mode; the modes are {known}")


def check_modes(modes):
    """Raise a one-line ``ValueError`` naming the first of ``modes`` (mode
    numbers, one per triangle) that is not a mode: the 3-bit field holds
    5 to 7 too, which the module shades as Gouraud, but no host sends them."""
    modes = np.asarray(modes).reshape(-1)
    bad = ~np.isin(modes, list(MODE_NAMES))
    if bad.any():
        t = int(np.argmax(bad))
        raise _not_a_mode(f"triangle {t}", int(modes[t]))


def triangle_command(xy, z, normals, face, mode, *, index=None, screen=SCREEN):
    """One TRIANGLE command from raw vertex positions (3, 2) in ``screen``,
    depths (3,), normals (3, 3), a face normal (3,) and a mode number;
    raises ``ValueError`` for a value outside its format or a mode that is
    not one (:func:`check_triangle`, :func:`check_modes`; ``index``
    numbers the triangle in the message)."""
    check_triangle(xy, z, normals, face, index=index, screen=screen)
    if mode not in MODE_NAMES:
        raise _not_a_mode("triangle" if index is None else f"triangle {index}", mode)
    return {"op": OP_TRIANGLE, "body": {"triangle": {
        "v": [{"x": int(xy[k][0]), "y": int(xy[k][1]), "z": int(z[k]),
               "normal": [int(c) for c in normals[k]]} for k in range(3)],
        "face": [int(c) for c in face], "mode": int(mode)}}}


def frame_commands(quantized, mode, setup, *, clear=False, read_out=False):
    """The command stream of one frame: CONFIG, (CLEAR), one TRIANGLE per
    triangle of ``quantized`` (a :class:`~hshade.model.host.QuantizedGeometry`)
    in ``mode`` (a number, or an array of one per triangle), (READ_OUT).
    Positions are checked against the format of its ``subpixel_bits``."""
    modes = np.broadcast_to(np.asarray(mode), (len(quantized),))
    check_modes(modes)
    commands = [{"op": OP_CONFIG, "body": {"config": setup.port_value()}}]
    if clear:
        commands.append({"op": OP_CLEAR, "body": {}})
    count = len(quantized)
    xy, z, normals = (np.asarray(a).astype(np.int64, copy=False) for a in
                      (quantized.xy, quantized.z, quantized.normals))
    xy, z, normals = xy.reshape(count, 3, 2), z.reshape(count, 3), normals.reshape(count, 3, 3)
    face = command_faces(quantized, modes)
    check_triangles(xy, z, normals, face, screen=_screen_of(quantized))
    # triangle_command of each, from Python lists made at once
    for pos, depth, norm, f, m in zip(xy.tolist(), z.tolist(), normals.tolist(), face.tolist(),
                                      modes.astype(np.int64).tolist()):
        commands.append({"op": OP_TRIANGLE, "body": {"triangle": {
            "v": [{"x": pos[k][0], "y": pos[k][1], "z": depth[k], "normal": norm[k]}
                  for k in range(3)],
            "face": f, "mode": m}}})
    if read_out:
        commands.append({"op": OP_READ_OUT, "body": {}})
    return commands
