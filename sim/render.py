"""Frames and cycle reports of a scene, from the model or the RTL.

An *engine* runs a frame's command stream: ``model`` (NumPy,
:func:`hshade.model.shader.shade`), ``rtl`` (the Amaranth simulator,
:func:`hshade.sim.engines.shader_sim.run_shader`) or ``verilator``
(:func:`hshade.sim.engines.verilator_shader.run_verilated_shader`). A frame of any
size is drawn in tiles of the module's buffers (:mod:`hshade.model.tiles`)
and assembled from their read-outs into a :class:`Frame`; the model alone
can also draw it in one viewport of its size, the reference.
"""

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..formats import BUILD_PARAMS, ShaderConfig
from ..model.shader import (OP_TRIANGLE, POLY_ID_WIDTH, frame_commands, shade,
                            shade_geometry)
from ..model.tiles import TileGrid, assemble
from .engines.runs import polygon_report
from .engines import select
from .host.commands import (DEFAULT_TILE, MODES, prepare, prepare_geometry, prepare_tiles,
                            threshold_of, tile_grid, tiled_stream)


#: ``prepare``, ``prepare_tiles``, ``tile_grid``, ``MODES`` and
#: ``DEFAULT_TILE`` are the host's (:mod:`hshade.sim.host.commands`), here
#: beside the frames they make.
__all__ = ["MODES", "ENGINES", "DEFAULT_TILE", "Frame", "prepare", "prepare_tiles", "tile_grid",
           "threshold_of", "run_frame", "report"]

#: The engines' names (:data:`hshade.sim.engines.select.ENGINES`).
ENGINES = tuple(select.ENGINES)
PAPER_CLOCK_MHZ = 68.9


@dataclass
class Frame:
    """One rendered frame: the image (height, width, 3) uint8, the depth
    buffer, every fragment (at frame coordinates), and per *polygon of the
    frame* whether it was shaded Phong. The frame's polygons are the
    scene's triangles as the host sends them, clipped to the vertex formats
    (:func:`~hshade.model.host.quantize`: a triangle that crosses the guard
    band's edge is cut into pieces, one wholly outside is dropped); a
    triangle that fits is one polygon. ``source`` is, per polygon, the
    scene's triangle it came from. A ``phong`` entry is ``None`` where an
    engine cannot see it: a polygon sent to no tile, or without fragments
    in the Verilator engine. ``phong_polygons`` is the module's own count
    of the polygons it shaded Phong (its status counter, so it covers
    polygons without fragments too); a polygon sent to several tiles is a
    polygon of the module in each, ``polygons_sent`` of them in all.
    ``tiles`` is the :class:`~hshade.model.tiles.TileGrid` (``None`` for
    the whole frame in one viewport) and ``sent`` the frame's polygon of
    each polygon sent."""
    rgb: np.ndarray
    depth: np.ndarray
    fragments: list
    phong: list
    phong_polygons: int
    run: object = None          # the RTL run (cycle stamps), if any
    commands: list = None
    tiles: TileGrid = None
    sent: np.ndarray = None
    source: np.ndarray = None

    @property
    def polygons(self):
        return len(self.phong)

    @property
    def polygons_sent(self):
        return len(self.phong) if self.sent is None else len(self.sent)


def _image_of(buffers):
    return np.asarray(buffers, dtype=np.uint8)


def _check_engine(engine, tile):
    select.engine_of(engine)
    if tile is None and engine != "model":
        raise ValueError(f"tile=None (the whole frame in one viewport) is the model engine's "
                         f"reference; the {engine} engine renders a frame in tiles of the "
                         f"module's buffers")


def run_frame(scene_spec, mode, engine, *, size=None, tile=DEFAULT_TILE, vcd=None,
              progress=False, stall=0.0, seed=0, subpixel_bits=None, build=None):
    """Render one frame of ``scene_spec`` (as :func:`prepare` takes it, at
    ``size``: N or (width, height), with ``subpixel_bits``) in ``mode``
    with ``engine``, on the module's ``build`` (:func:`build_params`).

    The frame is drawn in tiles of ``tile`` (tile_width, tile_height; the
    module's 64 x 64 by default), each a CLEAR at its origin, its
    triangles and a READ_OUT (:mod:`hshade.model.tiles`), and assembled from
    the read-outs. ``tile=None`` (the model engine only) draws the whole
    frame in one viewport of its size, shading the host's arrays at once
    (:func:`~hshade.model.shader.shade_geometry`): the reference the tiled
    frame equals pixel for pixel."""
    _check_engine(engine, tile)
    build = build_params(build)
    if tile is None:
        return _whole_frame(scene_spec, mode, size, subpixel_bits, build)
    stream = tiled_stream(scene_spec, mode, size, tile, subpixel_bits)
    scene, commands = stream.scene, stream.commands
    params = _tile_params(stream.grid, scene, build)
    run = _run_engine(engine, commands, scene, params, stall=stall, seed=seed, vcd=vcd,
                      progress=progress, name=f"{scene.name}_{mode}")
    rgb, depth = assemble(run.frames, stream.grid)
    return Frame(rgb=rgb, depth=depth, fragments=run.fragments,
                 phong=_per_polygon(_decisions(run, commands), stream.sent,
                                    len(stream.quantized)),
                 phong_polygons=run.status["phong_polygons"],
                 run=run if select.engine_of(engine).cycle_accurate else None,
                 commands=commands, tiles=stream.grid, sent=stream.sent,
                 source=stream.quantized.sources)



def build_params(build):
    """``build`` (a dict of :data:`BUILD_PARAMS`, or None: the default
    build) checked: a ``ValueError`` names an unknown key or a value no
    build has."""
    build = dict(build or {})
    unknown = sorted(set(build) - set(BUILD_PARAMS))
    if unknown:
        raise ValueError(f"unknown build parameter {unknown[0]!r}; choose from "
                         f"{', '.join(BUILD_PARAMS)}")
    ShaderConfig(**build)                          # a value no build has raises
    return build


def _tile_params(grid, scene, build):
    """The module's parameters for a frame of ``scene`` in tiles of
    ``grid``, on ``build``."""
    return ShaderConfig(width=grid.tile_width, height=grid.tile_height,
                        subpixel_bits=scene.subpixel_bits, **build)


def _whole_frame(scene_spec, mode, size, subpixel_bits, build):
    """The model's frame in one viewport of the frame's size."""
    scene, setup, quantized = prepare_geometry(scene_spec, mode, size, subpixel_bits)
    commands = frame_commands(quantized, MODES[mode], setup)
    params = dataclasses.replace(ShaderConfig.of(scene), **build)
    result = shade_geometry(quantized, MODES[mode], setup, params)
    return Frame(rgb=_image_of(result.buffers.rgb), depth=result.buffers.depth,
                 fragments=result.fragments, phong=result.phong,
                 phong_polygons=result.phong_polygons, commands=commands,
                 source=quantized.sources)


def _per_polygon(sent_phong, sent, count):
    """Per polygon of the frame (``count`` of them), its mode decision from
    those of the copies of it that were sent (one per tile, all the same
    decision: the vertex stage sees only the polygon and the
    configuration), ``None`` where none is known."""
    phong = [None] * count
    for polygon, decision in zip(sent.tolist(), sent_phong):
        if phong[polygon] is None:
            phong[polygon] = decision
    return phong


def _run_engine(engine, commands, scene, params, *, stall=0.0, seed=0, vcd=None,
                progress=False, name="frame"):
    """The command stream through ``engine``: a ShaderRun."""
    return select.run(engine, commands, params, stall=stall, seed=seed, vcd=vcd,
                      progress=progress, name=name, n_fragments=_pixels_estimate(scene))


def _decisions(run, commands):
    """Per polygon, whether it was shaded Phong: the vertex stage's decision
    as the Amaranth simulation watched it, or else from the ``phong`` bit of
    its fragments (None for a polygon without fragments)."""
    if run.phong:
        return run.phong
    count = sum(1 for c in commands if c["op"] == OP_TRIANGLE)
    seen = [None] * count
    polygons = _polygon_numbers([frag["poly"] for frag in run.fragments])
    for number, frag in zip(polygons.tolist(), run.fragments):
        if number < count and seen[number] is None:
            seen[number] = bool(frag["phong"])
    return seen


def _polygon_numbers(poly_ids):
    """The polygon ids of fragments in stream order, counted on past their
    wrap at 2^POLY_ID_WIDTH: polygons come out in order, so an id smaller
    than the one before has wrapped (a tiled frame can send more polygons
    than the ids number)."""
    ids = np.asarray(poly_ids, np.int64)
    wraps = np.cumsum(np.r_[0, np.diff(ids) < 0]) if len(ids) else ids
    return ids + (wraps << POLY_ID_WIDTH)


def _pixels_estimate(scene):
    """For the progress bar only."""
    return int(scene.width * scene.height * 0.6)


def report(scene_spec, mode, engine="rtl", *, size=None, tile=DEFAULT_TILE,
           clock_mhz=PAPER_CLOCK_MHZ, progress=False, subpixel_bits=None, build=None):
    """The per-polygon cycle table and the summary of ``hshade report``: the
    frame of :func:`run_frame` (in tiles of ``tile``, with
    ``subpixel_bits``) through a cycle-accurate engine on the module's
    ``build`` (:func:`build_params`), its fragments and read-out checked
    against the model's run of the same command stream."""
    if engine in select.ENGINES and not select.ENGINES[engine].cycle_accurate:
        raise ValueError("report needs a cycle-accurate engine: --engine rtl")
    _check_engine(engine, tile)
    if (isinstance(clock_mhz, bool) or not isinstance(clock_mhz, (int, float))
            or not (math.isfinite(clock_mhz) and clock_mhz > 0)):
        # the rates scale with it: a NaN would reach the JSON, which has none
        raise ValueError(f"clock_mhz must be a positive finite number, not {clock_mhz!r}")
    build = build_params(build)
    stream = tiled_stream(scene_spec, mode, size, tile, subpixel_bits)
    params = _tile_params(stream.grid, stream.scene, build)
    run = _run_engine(engine, stream.commands, stream.scene, params, progress=progress,
                      name=f"{stream.scene.name}_{mode}")
    _check_against_model(run, stream.commands, params)
    decisions = _decisions(run, stream.commands)
    modes = [None if p is None else "phong" if p else "flat" if mode == "flat" else "gouraud"
             for p in decisions]
    rows = polygon_report(stream.commands, run, modes, interval=params.pixel_interval)
    source = stream.quantized.sources
    for row, piece in zip(rows, stream.sent.tolist()):
        # the scene's triangle, and which polygon of the clipped frame
        row["triangle"], row["piece"] = int(source[piece]), piece
    summary = _summary(stream, mode, engine, run, rows, clock_mhz)
    summary["build"] = params.build
    return summary


def _check_against_model(run, commands, params):
    """A cycle-accurate ``run`` of ``commands`` equals the model's, fragment
    for fragment and read-out word for word."""
    model = shade(commands, params)
    if run.fragments != model.fragments:
        raise RuntimeError("the RTL's fragments differ from the model's; run the cosim tests")
    if run.frames != [word for frame in model.frames for word in frame]:
        raise RuntimeError("the RTL's read-out differs from the model's; run the cosim tests")


def steady_cycles_per_pixel(rows):
    """The steady state of a :func:`~hshade.sim.engines.shader_sim.polygon_report`:
    the cycles of every polygon after the first, divided by their pixels
    (None without a pixel there). The first polygon's cycles are the
    pipeline's latency, which the others' overlap."""
    later = rows[1:]
    pixels = sum(row["pixels"] for row in later)
    return sum(row["cycles"] for row in later) / pixels if pixels else None


def _summary(stream, mode, engine, run, rows, clock_mhz):
    """:func:`report`'s dict from the tiled stream, the run and its
    per-polygon ``rows``."""
    scene, grid, sent = stream.scene, stream.grid, stream.sent
    start = run.cmd_cycles[0]
    end = run.frag_cycles[-1] + 1 if run.frag_cycles else start
    total = end - start
    frame_total = run.frame_cycles[-1] + 1 - start if run.frame_cycles else total
    pixels = len(run.fragments)
    hz = clock_mhz * 1e6
    summary = {
        "scene": scene.name, "mode": mode, "engine": engine,
        "size": scene.width if scene.width == scene.height else [scene.width, scene.height],
        "width": scene.width, "height": scene.height,
        "tile": [grid.tile_width, grid.tile_height],
        "tiles": len(grid),
        "triangles": len(scene.geometry),
        "pieces": len(stream.quantized),
        "triangles_sent": len(sent),
        "polygons": rows,
        "total_cycles": total,
        "frame_cycles": frame_total,
        "readout_cycles": _readout_cycles(run.frame_cycles, grid),
        "pixels": pixels,
        "cycles_per_pixel": total / pixels if pixels else None,
        "steady_cycles_per_pixel": steady_cycles_per_pixel(rows),
        "phong_polygons": run.status["phong_polygons"],
        "clock_mhz": clock_mhz,
        "polygons_per_s": len(rows) * hz / total if total else None,
        "pixels_per_s": pixels * hz / total if total else None,
        "frames_per_s": hz / frame_total if frame_total else None,
        "status": run.status,
    }
    if scene.name == "square10":
        summary["cycles_per_square"] = total / 16
    return summary


def _readout_cycles(frame_cycles, grid):
    """The cycles the frame port streams: per READ_OUT (a tile's words, one
    per pixel of the tile), its last word's cycle less its first's, plus
    one."""
    per_tile = grid.tile_width * grid.tile_height
    if len(frame_cycles) != per_tile * len(grid):
        raise RuntimeError(f"the read-out has {len(frame_cycles)} words, not {per_tile} for "
                           f"each of {len(grid)} tiles")
    cycles = np.asarray(frame_cycles, np.int64).reshape(len(grid), per_tile)
    return int((cycles[:, -1] - cycles[:, 0] + 1).sum())
