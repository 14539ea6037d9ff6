"""Model of :mod:`hshade.hdl.shader`: a command stream to the fragments, the
frame and the counters, block by block (vertex stage, rasterizer, pixel
light unit, depth unit) with the RTL's integers."""

from dataclasses import dataclass, field

import numpy as np

from ..formats import NORMAL, SCREEN, SCREEN_DEPTH, DepthConfig, LightConfig, RasterConfig
from .depth import DepthBuffers, depth_test, frame_payloads
from .light import LightSetup, light
from .raster import rasterize
from .vertex import vertex_stage


__all__ = ["OP_CONFIG", "OP_TRIANGLE", "OP_CLEAR", "OP_READ_OUT", "POLY_ID_WIDTH",
           "ShaderParams", "ShadeRun", "shade", "check_triangle", "triangle_command",
           "frame_commands"]

OP_CONFIG, OP_TRIANGLE, OP_CLEAR, OP_READ_OUT = range(4)
POLY_ID_WIDTH = 16


@dataclass(frozen=True)
class ShaderParams:
    """The parameters of :class:`hshade.hdl.shader.ShadingModule`."""
    width: int = 64
    height: int = 64
    normalize: bool = True

    @property
    def raster(self):
        return RasterConfig(width=self.width, height=self.height, tag_width=1 + POLY_ID_WIDTH)

    @property
    def depth(self):
        return DepthConfig(width=self.width, height=self.height)

    @property
    def pixel_light(self):
        return LightConfig(normalize=self.normalize)


@dataclass
class ShadeRun:
    """What the module produced: every fragment (dicts as the ``frag``
    stream carries them), the read-out frames, the buffers at the end, and
    per polygon its mode decision."""
    fragments: list = field(default_factory=list)
    frames: list = field(default_factory=list)
    buffers: DepthBuffers = None
    phong: list = field(default_factory=list)      # per polygon, in order
    polygons: int = 0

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


def _shade_triangles(tris, first_poly, setup, params, run):
    """Vertex stage, rasterizer, pixel light unit and depth unit for a run of
    triangle commands."""
    normals = np.array([[v["normal"] for v in t["v"]] for t in tris], np.int64)
    face = np.array([t["face"] for t in tris], np.int64)
    mode = np.array([t["mode"] for t in tris], np.int64)
    rgb, phong = vertex_stage(normals, face, mode, setup, LightConfig())
    mask = (1 << POLY_ID_WIDTH) - 1
    raster_tris = []
    for k, t in enumerate(tris):
        attrs = normals[k] if phong[k] else rgb[k]
        poly = (first_poly + k) & mask
        raster_tris.append({
            "v": [{"x": v["x"], "y": v["y"], "z": v["z"], "attr": [int(a) for a in attrs[j]]}
                  for j, v in enumerate(t["v"])],
            "tag": int(phong[k]) | poly << 1})
    frags, _ = rasterize(raster_tris, params.raster)
    is_phong = (frags[:, 6] & 1).astype(bool)
    colour = frags[:, 3:6].copy()
    if is_phong.any():
        lit, _ = light(frags[is_phong, 3:6], setup, params.pixel_light)
        colour[is_phong] = lit
    results = depth_test([{"x": f[0], "y": f[1], "z": f[2], "rgb": c}
                          for f, c in zip(frags, colour)], run.buffers)
    for res, f in zip(results, frags):
        res["phong"] = int(f[6] & 1)
        res["poly"] = int(f[6] >> 1)
    run.fragments.extend(results)
    run.phong.extend(bool(p) for p in phong)


def shade(commands, params=ShaderParams()):
    """Run ``commands`` (dicts ``{"op", "body"}`` as the ``cmd`` stream takes
    them) through the model of the shading module."""
    run = ShadeRun(buffers=DepthBuffers(params.depth))
    setup = None
    batch = []

    def flush():
        nonlocal batch
        if batch:
            if setup is None:
                raise ValueError("a triangle came before the first CONFIG command")
            _shade_triangles(batch, run.polygons, setup, params, run)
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
        elif op == OP_READ_OUT:
            run.frames.append(frame_payloads(run.buffers))
        else:
            raise ValueError(f"unknown command op {op!r}")
    flush()
    return run


def _check_range(where, name, value, fmt, what):
    if not fmt.raw_min <= value <= fmt.raw_max:
        raise ValueError(f"{where}: {name} = {value} is outside the {what} range "
                         f"{fmt.raw_min}..{fmt.raw_max}")


def check_triangle(xy, z, normals, face, *, index=None):
    """Raise ``ValueError`` naming the triangle, the vertex, the field and the
    value if a raw vertex position, depth or normal does not fit its format
    (:data:`~hshade.formats.SCREEN`, :data:`~hshade.formats.SCREEN_DEPTH`,
    :data:`~hshade.formats.NORMAL`): the command fields hold only those bits,
    and a value cut to them is another triangle, silently. (The host clips
    its triangles to fit, :func:`hshade.model.host.quantize`.)"""
    triangle = "triangle" if index is None else f"triangle {index}"
    for k in range(3):
        where = f"{triangle} vertex {k}"
        _check_range(where, "x", int(xy[k][0]), SCREEN, "screen")
        _check_range(where, "y", int(xy[k][1]), SCREEN, "screen")
        _check_range(where, "z", int(z[k]), SCREEN_DEPTH, "depth")
        for c, axis in enumerate("xyz"):
            _check_range(where, f"normal {axis}", int(normals[k][c]), NORMAL, "normal")
    for c, axis in enumerate("xyz"):
        _check_range(triangle, f"face normal {axis}", int(face[c]), NORMAL, "normal")


def triangle_command(xy, z, normals, face, mode, *, index=None):
    """One TRIANGLE command from integer vertex positions (3, 2), depths
    (3,), normals (3, 3), a face normal (3,) and a mode number; raises
    ``ValueError`` for a value outside its format (:func:`check_triangle`;
    ``index`` numbers the triangle in the message)."""
    check_triangle(xy, z, normals, face, index=index)
    return {"op": OP_TRIANGLE, "body": {"triangle": {
        "v": [{"x": int(xy[k][0]), "y": int(xy[k][1]), "z": int(z[k]),
               "normal": [int(c) for c in normals[k]]} for k in range(3)],
        "face": [int(c) for c in face], "mode": int(mode)}}}


def frame_commands(quantized, mode, setup, *, clear=False, read_out=False):
    """The command stream of one frame: CONFIG, (CLEAR), one TRIANGLE per
    triangle of ``quantized`` (a :class:`~hshade.model.host.QuantizedGeometry`)
    in ``mode`` (a number, or an array of one per triangle), (READ_OUT)."""
    modes = np.broadcast_to(np.asarray(mode), (len(quantized),))
    commands = [{"op": OP_CONFIG, "body": {"config": setup.port_value()}}]
    if clear:
        commands.append({"op": OP_CLEAR, "body": {}})
    commands += [triangle_command(quantized.xy[t], quantized.z[t], quantized.normals[t],
                                  quantized.face[t], modes[t], index=t)
                 for t in range(len(quantized))]
    if read_out:
        commands.append({"op": OP_READ_OUT, "body": {}})
    return commands
