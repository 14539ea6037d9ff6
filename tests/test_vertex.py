"""The vertex stage: light passes per mode and the H-test decision, RTL
against model, with random gaps and stalls."""

import numpy as np
import pytest

from hshade.formats import NORMAL
from hshade.hdl.light import CONFIG_LAYOUT
from hshade.hdl.vertex import VertexStage
from hshade.model.light import setup_set
from hshade.model.vertex import ADAPTIVE, FLAT, GOURAUD, PHONG, HTEST, vertex_stage
from hshade.sim.engines.harness import pack, run_stream, CosimMismatch


def _units(rng, shape):
    v = rng.normal(size=shape + (3,))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def triangles(count, seed, modes=(FLAT, GOURAUD, PHONG, HTEST, ADAPTIVE)):
    rng = np.random.default_rng(seed)
    normals = NORMAL.quantize(_units(rng, (count, 3)))
    face = NORMAL.quantize(_units(rng, (count,)))
    mode = rng.choice(modes, count)
    items = [{"v": [{"x": k, "y": -k, "z": t, "normal": list(map(int, normals[t, k]))}
                    for k in range(3)],
              "face": list(map(int, face[t])), "mode": int(mode[t]), "poly": t}
             for t in range(count)]
    return normals, face, mode, items


def run_vertex(items, setup, **kwargs):
    dut = VertexStage()

    async def configure(ctx):
        ctx.set(dut.setup.as_value(), pack(CONFIG_LAYOUT, setup.port_value()))
    return dut, run_stream(dut, items, setup=configure, **kwargs)


def check(items, outputs, rgb, phong):
    assert len(outputs) == len(items)
    for t, out in enumerate(outputs):
        where = f"triangle {t} (mode {items[t]['mode']})"
        if out["tri"] != items[t]:
            raise CosimMismatch(f"{where}: the triangle came out changed")
        if out["phong"] != int(phong[t]):
            raise CosimMismatch(f"{where}: RTL phong={out['phong']}, model {int(phong[t])}")
        if not phong[t] and out["rgb"] != rgb[t].tolist():
            raise CosimMismatch(f"{where}: RTL colours {out['rgb']}, model {rgb[t].tolist()}")


@pytest.mark.parametrize("seed", [1, 2])
def test_vertex_stage_matches_model(seed):
    setup = setup_set(4, seed=seed)[seed]
    normals, face, mode, items = triangles(120, seed)
    _, run = run_vertex(items, setup, gap=0.3, stall=0.3, seed=seed)
    check(items, run.outputs, *vertex_stage(normals, face, mode, setup))


def test_htest_decides_per_polygon():
    """With T = 0 every lit vertex passes the test; with T at the maximum none."""
    normals, face, mode, items = triangles(20, 5, modes=(HTEST,))
    for threshold, expect in ((0, True), ((1 << 16) - 1, False)):
        setup = setup_set(1)[0]
        setup = type(setup)(**{**setup.__dict__, "threshold": threshold})
        rgb, phong = vertex_stage(normals, face, mode, setup)
        front = (normals.astype(float) @ np.array(setup.half) > 0).any(axis=1)
        assert (phong == (front if expect else False)).all()
        _, run = run_vertex(items, setup)
        check(items, run.outputs, rgb, phong)


@pytest.mark.parametrize("mode,cycles_per_triangle", [(FLAT, 2), (GOURAUD, 6), (HTEST, 6),
                                                      (ADAPTIVE, 8), (PHONG, 1)])
def test_pass_rate(mode, cycles_per_triangle):
    """At full rate a triangle costs two cycles per light pass (at least one)."""
    normals, face, modes, items = triangles(40, 9, modes=(mode,))
    setup = setup_set(1)[0]
    dut, run = run_vertex(items, setup)
    steady = run.in_cycles[-1] - run.in_cycles[10]
    assert steady <= cycles_per_triangle * (len(items) - 11) + 2
    check(items, run.outputs, *vertex_stage(normals, face, modes, setup))
