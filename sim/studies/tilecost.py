"""What tiling costs: a frame drawn in tiles of several sizes against the
same frame drawn by one module whose buffers hold the whole frame, through
a cycle-accurate engine (``hshade tiles``).

Both are the command streams of :func:`hshade.sim.render.report`: per tile
CLEAR, its triangles and a READ_OUT that clears behind it; the untiled
module is the frame as one tile. ``frame_cycles`` runs from the first
command taken to the last pixel read out, so each figure includes the
read-out (one pixel a cycle over the buffers: the frame's pixels, plus the
part of the last column and row of tiles that lies outside the frame).
"""

from ..render import report


__all__ = ["tile_cost"]


def _figures(rep):
    """The cost figures of one :func:`~hshade.sim.render.report`."""
    frame = rep["frame_cycles"]
    return {"tile": list(rep["tile"]), "tiles": rep["tiles"],
            "triangles": rep["triangles"], "triangles_sent": rep["triangles_sent"],
            "frame_cycles": frame, "readout_cycles": rep["readout_cycles"],
            "readout_share": rep["readout_cycles"] / frame, "pixels": rep["pixels"]}


def tile_cost(scene, mode, size, tiles, *, engine="verilator"):
    """The cost of drawing ``scene`` (a name or a scene file) at ``size``
    (width, height) in ``mode`` in each tile of ``tiles`` ((width, height)
    pairs), against the frame as one tile. Returns a dict: ``untiled`` and
    ``tiled`` (one per tile size), each with ``frame_cycles``,
    ``readout_cycles``, ``readout_share``, ``triangles_sent`` and the
    pixels drawn; each tiled entry also ``extra`` (its frame cycles over
    the untiled module's, less one)."""
    whole = _figures(report(scene, mode, engine, size=size, tile=tuple(size)))
    tiled = []
    for tile in tiles:
        row = _figures(report(scene, mode, engine, size=size, tile=tuple(tile)))
        if row["pixels"] != whole["pixels"]:
            raise RuntimeError(f"tiles {tile} drew {row['pixels']} fragments, the untiled "
                               f"module {whole['pixels']}")
        row["extra"] = row["frame_cycles"] / whole["frame_cycles"] - 1
        tiled.append(row)
    return {"scene": scene, "mode": mode, "size": list(size), "engine": engine,
            "untiled": whole, "tiled": tiled}


def format_cost(cost):
    """The table ``hshade tiles`` prints."""
    w, h = cost["size"]
    lines = [f"{cost['scene']} {w}x{h} {cost['mode']} ({cost['engine']}), "
             f"{cost['untiled']['triangles']} triangles",
             f"{'tile':>9} {'tiles':>5} {'sent':>7} {'frame cycles':>12} {'read-out':>8} "
             f"{'vs untiled':>10}"]

    def line(name, row, extra):
        lines.append(f"{name:>9} {row['tiles']:>5} {row['triangles_sent']:>7} "
                     f"{row['frame_cycles']:>12,} {row['readout_share']:>8.1%} {extra:>10}")
    line("untiled", cost["untiled"], "")
    for row in cost["tiled"]:
        line("x".join(map(str, row["tile"])), row, f"{row['extra']:+.1%}")
    return "\n".join(lines)
