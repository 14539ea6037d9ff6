"""The set-up's triangle steps (its front): the vertices moved to the
tile's coordinates and sorted by y, their differences, pixel rows and
bounding box, the area and its normalization. The triangle waits at the
last step while its lanes are issued (:mod:`.issue`)."""

from types import SimpleNamespace

from amaranth.hdl import Signal, Mux, Cat, Const, signed

from ...formats import TILE_XY, RASTER_ATTRS, unsigned_width
from ..arith import leading_one
from .bundles import bundle
from .records import tile_vertex_layout


__all__ = ["triangle_steps", "pixel_row"]


def triangle_steps(stage, cfg, lay, tri_in, origin):
    """The triangle steps on ``stage`` (``lay``: :func:`.bundles.setup_bundles`)
    from stream ``tri_in`` and the tile's ``origin``: the triangle at the
    last step (:func:`_triangle_out`)."""
    tri = _sort(stage, cfg, tri_in, origin)
    tri = _differences(stage, cfg, lay, tri)
    tri = _area(stage, cfg, lay, tri)
    tri = _normalize(stage, cfg, tri)
    return _triangle_out(stage, tri)


def _tile_vertex(cfg, v, origin):
    """Vertex ``v`` in the tile's coordinates: its position less the tile's
    ``origin`` (whole pixels), its depth and attributes as they are."""
    bits, width = cfg.subpixel_bits, cfg.tile_xy.width
    return Cat((v.x - (origin.x << bits))[:width], (v.y - (origin.y << bits))[:width],
               v.z, v.attr)


def _sort(stage, cfg, tri_in, origin):
    """Steps 1 and 2: the order of the vertices' y (ties by input
    position), with the vertices moved to the tile's coordinates beside it
    (a translation keeps the order); then the vertices sorted by it. Marks
    the input, the origin, the tag and the valid bit at step 0."""
    tri = stage.mark(tri_in.payload, 0)
    origin = stage.mark(origin, 0)
    verts = [tri.v[k] for k in range(3)]
    with stage.step("order"):
        raw = [stage.reg(_tile_vertex(cfg, v, origin), name=f"v{k}",
                         shape=tile_vertex_layout(cfg)) for k, v in enumerate(verts)]
        before = {(j, k): stage.reg(verts[j].y <= verts[k].y, name=f"before{j}{k}")
                  for j in range(3) for k in range(j + 1, 3)}

    def is_before(j, k):
        return before[(j, k)] if j < k else ~before[(k, j)]
    with stage.step("sort"):
        ranks = [sum(is_before(j, k) for j in range(3) if j != k) for k in range(3)]
        srt = [stage.reg(Mux(ranks[0] == k, raw[0], Mux(ranks[1] == k, raw[1], raw[2])),
                         name=f"v{k}", shape=tile_vertex_layout(cfg)) for k in range(3)]
    return SimpleNamespace(v=srt, tag=tri.tag, valid=stage.mark(tri_in.valid, 0))


def pixel_row(cfg, y):
    """The first pixel row whose centre is at or below ``y`` (vertex units),
    ceil(y / P - 1/2) (:func:`hshade.model.setup.pixel_row`)."""
    return (((y << 1) + (cfg.subpixel_one - 1)) >> (cfg.subpixel_bits + 1))[:TILE_XY.width]


def _differences(stage, cfg, lay, tri):
    """Step 3: the differences, pixel rows and bounding box of the sorted
    vertices; each vertex's channel values (depth, widened to signed, then
    the attributes)."""
    v0, v1, v2 = tri.v
    x0, y0, x1, y1, x2, y2 = v0.x, v0.y, v1.x, v1.y, v2.x, v2.y
    # every vertex at or left of column 0's centre, or right of the last
    # column's: no centre inside, nor on a left edge
    # (:func:`hshade.model.setup.off_columns`)
    left, right = cfg.centre_columns
    with stage.step("differences"):
        geo = bundle(stage, lay.geo, {
            "x0": x0, "y0": y0, "x1": x1, "y1": y1,
            "dx1": x1 - x0, "dy1": y1 - y0, "dx2": x2 - x0, "dy2": y2 - y0,
            "dx12": x2 - x1, "dy12": y2 - y1,
            "r0": pixel_row(cfg, y0), "r1": pixel_row(cfg, y1), "r2": pixel_row(cfg, y2),
            "off_x": ((x0 <= left) & (x1 <= left) & (x2 <= left))
                     | ((x0 > right) & (x1 > right) & (x2 > right)),
        }, name="geo")
        vals = Signal(lay.vals, name=stage.full_name("vals"), reset_less=True)
        with stage.m.If(stage.advance):
            for k, v in enumerate(tri.v):
                stage.m.d.sync += vals[0][k].eq(Cat(v.z, Const(0, 1)).as_signed())
                stage.m.d.sync += [vals[1 + a][k].eq(v.attr[a]) for a in range(RASTER_ATTRS)]
        stage.made(vals, *tri.v)
    return SimpleNamespace(geo=geo, vals=vals, tag=tri.tag, valid=tri.valid)


def _clamp_row(cfg, row):
    return Mux(row < 0, 0, Mux(row > cfg.height, cfg.height, row))


def _area(stage, cfg, lay, tri):
    """Steps 4 and 5: the area's products, the rows (first visible,
    switch, past last), the edges' visibility, the rows they skip above the
    viewport and their first rows' offsets from their top vertices; then
    the area, its negation (for its magnitude a step later) and the empty
    flag."""
    g = tri.geo
    one = cfg.subpixel_one
    with stage.step("products"):
        edges = []
        for e, (yt, rt, rb) in enumerate([(g.y0, g.r0, g.r2), (g.y0, g.r0, g.r1),
                                          (g.y1, g.r1, g.r2)]):
            # a visible row: max(rt, 0) < min(rb, height), as compares side by
            # side; T0, the first row's centre below the top vertex, doubled
            edges.append(bundle(stage, lay.visibility, {
                "vis": (rt < rb) & (rb > 0) & (rt < cfg.height),
                "skip": Mux(rt < 0, -rt, 0),
                "t0": (one - (yt << 1))[:cfg.subpixel_bits + 1],
                "multi": rb > rt + 1,
            }, name=f"edge{e}"))
        p1 = stage.product(g.dx1, g.dy2, name="p1")
        p2 = stage.product(g.dx2, g.dy1, name="p2")
        # the rows are in order, so the switch row clamped to the viewport is
        # also clamped to the triangle's visible rows
        y_start = stage.reg(Mux(g.r0 < 0, 0, g.r0), name="ystart", shape=TILE_XY.shape)
        y_end = stage.reg(Mux(g.r2 > cfg.height, cfg.height, g.r2), name="yend",
                          shape=TILE_XY.shape)
        y_switch = stage.reg(_clamp_row(cfg, g.r1), name="yswitch", shape=TILE_XY.shape)
        no_rows = (g.r0 >= g.r2) | (g.r0 >= cfg.height) | (g.r2 <= 0)
        empty = stage.reg(g.off_x | no_rows, name="empty")
    with stage.step("area"):
        area = p1 - p2
        return SimpleNamespace(
            **vars(tri), edges=edges, y_start=y_start, y_end=y_end, y_switch=y_switch,
            area=stage.reg(area, name="area", shape=signed(cfg.area_width)),
            narea=stage.reg(p2 - p1, name="narea", shape=signed(cfg.area_width)),
            empty=stage.reg(empty | (area == 0), name="empty"))


def _normalize(stage, cfg, tri):
    """Steps 6 and 7: the leading one of |area|; then |area| normalized to
    AREA_NORM_BITS bits (truncated), its shift and its sign."""
    mag_width = cfg.area_width - 1
    with stage.step("lead"):
        mag = Mux(tri.area < 0, tri.narea, tri.area)[:mag_width]
        msb = stage.reg(leading_one(mag), name="msb", shape=range(mag_width))
        mag = stage.reg(mag, name="mag")
        neg = stage.reg(tri.area < 0, name="neg")
    with stage.step("normalize"):
        top = mag_width - 1
        norm = (mag << (top - msb)[:unsigned_width(top)])[:mag_width]
        return SimpleNamespace(
            **vars(tri), area_n=stage.reg(norm[mag_width - cfg.AREA_NORM_BITS:], name="arean"),
            shift=stage.reg(msb - (cfg.AREA_NORM_BITS - 1), name="ashift", shape=signed(6)),
            neg=stage.reg(neg, name="neg"))


def _triangle_out(stage, tri):
    """The triangle at its last step (the triangle steps' latency), where
    the lanes are issued from; its valid bit and empty flag there and a
    step before, which the triangle steps' enable reads ahead."""
    names = ("geo", "vals", "y_start", "y_end", "y_switch", "area_n", "shift", "neg", "empty")
    out = stage.outputs({**{k: getattr(tri, k) for k in names},
                         **{f"edge{e}": v for e, v in enumerate(tri.edges)}})
    last = stage.latency
    return SimpleNamespace(
        **{k: out[k] for k in names}, edges=[out[f"edge{e}"] for e in range(3)],
        tag=stage.at(tri.tag, last, name="tag"),
        empty_before=stage.at(tri.empty, last - 1),
        valid=stage.at(tri.valid, last, name="valid", control=True),
        valid_before=stage.at(tri.valid, last - 1, name="valid", control=True))
