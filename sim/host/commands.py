"""A scene's command streams, as the host sends them: one frame in one
viewport (:func:`prepare`) or in tiles of the module's buffers
(:func:`prepare_tiles`), with the scene and its light configuration."""

import dataclasses
from dataclasses import dataclass

import numpy as np

from ...formats import MODE_NUMBERS, ShaderConfig
from ...model.light import LightSetup
from ...model.scene import get_scene, mode_threshold
from ...model.shader import frame_commands
from ...model.tiles import TileGrid, bin_triangles, sent_triangles, tiled_commands


__all__ = ["MODES", "DEFAULT_TILE", "prepare", "prepare_tiles", "tile_grid", "prepare_geometry",
           "TiledStream", "tiled_stream", "threshold_of"]

#: The modes by name, as the CLI spells them (:data:`hshade.formats.MODE_NUMBERS`).
MODES = MODE_NUMBERS

#: The module's tile, its buffers' default viewport (``ShadingModule()``).
DEFAULT_TILE = (ShaderConfig().width, ShaderConfig().height)


def prepare(scene_spec, mode, size=None, *, subpixel_bits=None):
    """The scene, its configuration and the command stream of one frame
    drawn in one viewport. ``scene_spec``: a built-in scene's name, a scene
    file's path, or a :class:`~hshade.model.scene.Scene` (built for its own
    size: a ``size`` other than it raises ``ValueError``); ``size`` is N
    for N x N or (width, height); ``subpixel_bits``, if not None, replaces
    the scene's (the fractional bits of the positions sent).
    :func:`prepare_tiles` gives a tiled frame's stream."""
    scene, setup, quantized = prepare_geometry(scene_spec, mode, size, subpixel_bits)
    return scene, setup, frame_commands(quantized, MODES[mode], setup)


def prepare_tiles(scene_spec, mode, *, size=None, tile=DEFAULT_TILE, subpixel_bits=None):
    """The scene, its configuration, its :class:`~hshade.model.tiles.TileGrid`
    of ``tile`` (tile_width, tile_height), the frame's polygon (the clipped
    triangle, :class:`Frame`) of each polygon sent and the tiled command
    stream (:func:`~hshade.model.tiles.tiled_commands`); ``subpixel_bits``
    as :func:`prepare` takes it."""
    stream = tiled_stream(scene_spec, mode, size, tile, subpixel_bits)
    return stream.scene, stream.setup, stream.grid, stream.sent, stream.commands


@dataclass
class TiledStream:
    """What :func:`prepare_tiles` makes, with the quantized geometry whose
    polygons ``sent`` numbers."""
    scene: object
    setup: LightSetup
    quantized: object
    grid: TileGrid
    sent: np.ndarray
    commands: list


def tiled_stream(scene_spec, mode, size, tile, subpixel_bits):
    """:func:`prepare_tiles`' stream, with the quantized geometry."""
    scene, setup, quantized = prepare_geometry(scene_spec, mode, size, subpixel_bits)
    grid = tile_grid(scene, tile)
    bins = bin_triangles(quantized.xy, grid, subpixel_bits=quantized.subpixel_bits)
    commands = tiled_commands(quantized, MODES[mode], setup, grid, bins=bins)
    return TiledStream(scene, setup, quantized, grid, sent_triangles(bins), commands)


def tile_grid(scene, tile):
    """The :class:`~hshade.model.tiles.TileGrid` of ``scene``'s frame in
    tiles of ``tile``: (tile_width, tile_height), or N for N x N."""
    if isinstance(tile, (int, np.integer)) and not isinstance(tile, bool):
        tile = (tile, tile)
    if not (isinstance(tile, (tuple, list)) and len(tile) == 2):
        raise TypeError(f"tile must be (tile_width, tile_height), N or None, not {tile!r}")
    return TileGrid(scene.width, scene.height, *tile)


def prepare_geometry(scene_spec, mode, size=None, subpixel_bits=None):
    """The host's side of :func:`prepare` up to the host's arrays: the scene (with
    ``subpixel_bits``, if not None), its configuration and its
    :class:`~hshade.model.host.QuantizedGeometry`."""
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; choose from {', '.join(MODES)}")
    scene = get_scene(scene_spec, size)
    if subpixel_bits is not None:
        scene = dataclasses.replace(scene, subpixel_bits=subpixel_bits)
    quantized = scene.quantize()
    setup = LightSetup.from_lighting(
        scene.lighting, threshold=threshold_of(scene.lighting, mode, quantized.normals))
    return scene, setup, quantized


def threshold_of(lighting, mode="htest", normals=None):
    """The threshold T of a frame in ``mode``: the scene's, or derived from
    its material, and in adaptive mode from the frame's raw vertex
    ``normals`` (:func:`~hshade.model.scene.mode_threshold`)."""
    return mode_threshold(lighting, mode, normals)
