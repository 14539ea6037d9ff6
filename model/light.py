"""Model of :mod:`hshade.hdl.light`: Eq. 1 with the RTL's integers, block by
block, vectorized over arrays of normals; its float64 ideal; the test set of
normals and configurations; and the accuracy figure of ``hshade accuracy``.

Eq. 1 per channel c, with the light's colour folded into the material by
the host (``ambient = Ia·ka``, ``diffuse = Il·kd``, ``specular = Il·ks``)::

    I_c = ambient_c + diffuse_c · max(L·N, 0) + specular_c · max(N·H, 0)^n

Corner cases (the same in the RTL, the model and the ideal):

- back-facing, L·N <= 0: no diffuse and no specular term (ambient only);
- N·H <= 0: no specular term;
- a zero normal: L·N = 0, so ambient only (with ``normalize`` as well);
- the sum saturates at the largest 8-bit intensity, 255/256;
- the H-test flag is N·H > T on the exact, unnormalized N·H.
"""

import math
from dataclasses import dataclass, replace

import numpy as np

from ..formats import (NORMAL, DOT, COEF, DOT_SUM, NORM_DOT, COLOR_SUM, INTENSITY,
                       LIGHT_MAX_EXPONENT, LightConfig, quantize_unit)
from .arith import as_int, floor_at_min, round_shift_right
from .exp2 import exp2
from .log2 import log2
from .power import power, scale_log
from .scene import Lighting, auto_threshold


__all__ = ["LightSetup", "dot_sums", "light_terms", "light", "light_ideal", "eq1",
           "corner_normals", "setup_corner_normals", "normal_set", "lighting_set", "setup_set",
           "setup_normals", "REL_FLOOR_LSB", "accuracy_domain", "light_accuracy",
           "FLOAT_EXPONENTS", "float_lightings", "light_float_accuracy"]


def _check_raw(name, values, fmt, count):
    values = tuple(int(v) for v in np.atleast_1d(values))
    if len(values) != count:
        raise ValueError(f"{name} must have {count} components, not {len(values)}")
    for v in values:
        if not fmt.raw_min <= v <= fmt.raw_max:
            raise ValueError(f"{name}: {v} is out of the {fmt.name} range "
                             f"{fmt.raw_min}..{fmt.raw_max}")
    return values


@dataclass(frozen=True)
class LightSetup:
    """The light unit's ``config`` port, as raw integers.

    ``light`` (L, towards the light) and ``half`` (H, the halfway vector) in
    :data:`NORMAL`, unit length; ``ambient``, ``diffuse``, ``specular`` per
    channel in :data:`COEF` (Ia·ka, Il·kd, Il·ks); ``exponent`` n, 0..255
    (specified for 1..128); ``threshold`` T of the H-test in :data:`DOT`.
    """
    light: tuple
    half: tuple
    ambient: tuple
    diffuse: tuple
    specular: tuple
    exponent: int
    threshold: int

    def __post_init__(self):
        for name, fmt in (("light", NORMAL), ("half", NORMAL), ("ambient", COEF),
                          ("diffuse", COEF), ("specular", COEF)):
            object.__setattr__(self, name, _check_raw(name, getattr(self, name), fmt, 3))
        n_max = (1 << LIGHT_MAX_EXPONENT.bit_length()) - 1
        if isinstance(self.exponent, bool) or not 0 <= int(self.exponent) <= n_max:
            raise ValueError(f"exponent must be from 0 to {n_max}, not {self.exponent!r}")
        object.__setattr__(self, "exponent", int(self.exponent))
        object.__setattr__(self, "threshold", _check_raw("threshold", self.threshold, DOT, 1)[0])

    @classmethod
    def from_lighting(cls, lighting, threshold=None):
        """Quantize a float lighting: anything with unit vectors ``L`` and
        ``H``, per-channel ``ambient``, ``diffuse``, ``specular`` (the light
        colour already folded in), ``shininess`` and ``threshold`` (or the
        ``threshold`` argument), like :class:`hshade.model.scene.Lighting`.
        Without either, T is derived from the material
        (:func:`hshade.model.scene.auto_threshold`), as the scenes do. L
        and H are rounded by :func:`hshade.formats.quantize_unit`, their
        lengths kept closest to 1: the unit takes them as unit vectors."""
        t = lighting.threshold if threshold is None else threshold
        if t is None:
            t = auto_threshold(lighting)
        return cls(light=quantize_unit(lighting.L), half=quantize_unit(lighting.H),
                   ambient=COEF.quantize(lighting.ambient),
                   diffuse=COEF.quantize(lighting.diffuse),
                   specular=COEF.quantize(lighting.specular),
                   exponent=int(lighting.shininess), threshold=int(DOT.quantize(t)))

    def port_value(self):
        """The payload for :func:`hshade.sim.engines.harness.pack` of the unit's
        ``CONFIG_LAYOUT``."""
        return {"light": list(self.light), "half": list(self.half),
                "ambient": list(self.ambient), "diffuse": list(self.diffuse),
                "specular": list(self.specular), "exponent": self.exponent,
                "threshold": self.threshold}


def _normals(normals):
    normals = as_int(normals)
    if normals.ndim != 2 or normals.shape[1] != 3:
        raise ValueError(f"normals must be an (M, 3) array, not of shape {normals.shape}")
    if len(normals) and (normals.min() < NORMAL.raw_min or normals.max() > NORMAL.raw_max):
        raise ValueError("normals out of the NORMAL range")
    return normals


def dot_sums(normals, setup):
    """Stage 1: the exact L·N, N·H and N·N in :data:`DOT_SUM` (raw int64)."""
    # by component, each a contiguous column: exact integers, and several
    # times faster than an int64 matrix product on a strided array
    x, y, z = (np.ascontiguousarray(c) for c in _normals(normals).T)
    (lx, ly, lz), (hx, hy, hz) = setup.light, setup.half
    ln = x * lx + y * ly + z * lz
    nh = x * hx + y * hy + z * hz
    nn = x * x + y * y + z * z
    return ln, nh, nn


def _to_dot(s, cfg):
    """DOT_SUM to DOT: rounded half up, clamped to [0, DOT.raw_max]."""
    return np.clip(round_shift_right(s, cfg.dot_round_bits), 0, DOT.raw_max)


def _to_norm_dot(s, cfg):
    return np.clip(round_shift_right(s, cfg.norm_round_bits), 0, NORM_DOT.raw_max)


def light_terms(normals, setup, cfg=LightConfig()):
    """Every intermediate of the unit, by name: the exact sums, the flags
    ``back`` (L·N <= 0) and ``highlight`` (N·H > T), and the colour
    multipliers' operands ``diffuse_term`` and ``specular_term`` (DOT)."""
    ln, nh, nn = dot_sums(normals, setup)
    back = ln <= 0
    highlight = nh > (setup.threshold << cfg.dot_round_bits)
    t = {"ln": ln, "nh": nh, "nn": nn, "back": back, "highlight": highlight}
    n = setup.exponent
    if not cfg.normalize:
        d, s = _to_dot(ln, cfg), _to_dot(nh, cfg)
        t.update(ln_dot=d, nh_dot=s)
        spec = power(s, n, cfg.power)
        diffuse = d
    else:
        w = {k: _to_norm_dot(v, cfg) for k, v in (("ln", ln), ("nh", nh), ("nn", nn))}
        logs, zeros = {}, {}
        for k, v in w.items():
            logs[k], zeros[k] = log2(v, cfg.norm_log2)
            t[f"{k}_norm"], t[f"{k}_log"] = v, logs[k]
        # 2 log2(x / |N|) = 2 log2 x - log2(N.N), with log_frac + 1 fraction bits
        width = cfg.norm_exp2.in_width          # its least value is norm_floor
        y_d = floor_at_min(np.minimum(2 * logs["ln"] - logs["nn"], 0), width)
        d_h = floor_at_min(2 * logs["nh"] - logs["nn"], width)
        y_s = scale_log(d_h, n, cfg.norm_power)
        t.update(diffuse_log=y_d, specular_log=y_s)
        diffuse = np.where(zeros["ln"] | zeros["nn"], 0, exp2(y_d, cfg.norm_exp2)[0])
        spec = np.where(zeros["nh"] | zeros["nn"], 0, exp2(y_s, cfg.norm_exp2)[0])
    t["diffuse_term"] = diffuse
    t["specular_term"] = np.where(back, 0, spec)
    return t


def light(normals, setup, cfg=LightConfig()):
    """The unit's outputs for raw ``normals`` (M, 3): ``(rgb, highlight)``,
    rgb an (M, 3) array of :data:`INTENSITY` raw values."""
    t = light_terms(normals, setup, cfg)
    amb, kd, ks = (as_int(getattr(setup, k)) for k in ("ambient", "diffuse", "specular"))
    # ambient + diffuse + specular, rounded half up and saturated: in place,
    # with the ambient and the rounding's half folded into one constant, and
    # channel-major (3, M), so that NumPy's inner loops run over the normals,
    # not over three channels
    bits = cfg.out_round_bits
    total = kd[:, None] * t["diffuse_term"]
    total += ks[:, None] * t["specular_term"]
    total += ((amb << (COLOR_SUM.frac_bits - COEF.frac_bits)) + ((1 << bits) >> 1))[:, None]
    total >>= bits
    np.minimum(total, INTENSITY.raw_max, out=total)
    return total.T, t["highlight"]


def eq1(ln, nh, ambient, diffuse, specular, exponent, *, gate=True):
    """float64 Eq. 1 from the dot products ``ln`` and ``nh`` (M,) and the
    per-channel coefficients, in INTENSITY LSBs (0..255, saturated as the
    unit saturates), (M, 3)::

        I_c = ambient_c + diffuse_c max(L.N, 0) + specular_c max(N.H, 0)^n

    With ``gate`` (the unit's rule) a normal with L.N <= 0 gets neither the
    diffuse nor the specular term; without it, Eq. 1 as the paper prints
    it, where a back-lit normal still has a highlight if N.H > 0."""
    lit = ln > 0 if gate else np.ones(np.shape(ln), bool)
    diffuse_t = np.maximum(ln, 0.0)
    specular_t = np.where(lit & (nh > 0), np.maximum(nh, 0.0) ** exponent, 0.0)
    total = (np.asarray(ambient, np.float64) + diffuse_t[:, None] * np.asarray(diffuse, np.float64)
             + specular_t[:, None] * np.asarray(specular, np.float64))
    return np.clip(total * INTENSITY.one, 0.0, INTENSITY.raw_max)


def _float_normals(normals, normalize):
    """Raw normals as float64, each divided by its exact length with
    ``normalize`` (a zero normal stays zero)."""
    n = _normals(normals) / NORMAL.one
    if normalize:
        length = np.linalg.norm(n, axis=1, keepdims=True)
        n = np.divide(n, length, out=np.zeros_like(n), where=length > 0)
    return n


def light_ideal(normals, setup, *, normalize):
    """float64 Eq. 1 of the same quantized normals and configuration, in
    INTENSITY LSBs (0..255, saturated), and the H-test flag. With
    ``normalize`` each normal is first divided by its exact length."""
    n = _float_normals(normals, normalize)
    L, H = (np.asarray(getattr(setup, k), np.float64) / NORMAL.one for k in ("light", "half"))
    amb, kd, ks = (np.asarray(getattr(setup, k), np.float64) / COEF.one
                   for k in ("ambient", "diffuse", "specular"))
    rgb = eq1(n @ L, n @ H, amb, kd, ks, setup.exponent)
    raw_nh = (_normals(normals) / NORMAL.one) @ H
    return rgb, raw_nh > setup.threshold / DOT.one


# -- the test set -------------------------------------------------------------

def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _sphere(count):
    """``count`` unit vectors spread evenly over the sphere (a Fibonacci
    lattice)."""
    k = np.arange(count) + 0.5
    z = 1 - 2 * k / count
    r = np.sqrt(1 - z * z)
    phi = k * math.pi * (3 - math.sqrt(5))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def _random_units(rng, count):
    return _unit(rng.normal(size=(count, 3)))


def _tilt(rng, axes, max_angle):
    """Each of ``axes`` tilted by a random angle up to ``max_angle`` in a
    random direction."""
    perp = _unit(np.cross(axes, _random_units(rng, len(axes))))
    angle = rng.uniform(0, max_angle, (len(axes), 1))
    return np.cos(angle) * axes + np.sin(angle) * perp


def corner_normals():
    """Named degenerate normals, raw."""
    one, big, low = NORMAL.one, NORMAL.raw_max, NORMAL.raw_min
    axes = [v for a in range(3) for v in (np.eye(3, dtype=np.int64)[a] * one,
                                          -np.eye(3, dtype=np.int64)[a] * one)]
    return np.array([
        [0, 0, 0],                                        # zero normal
        *axes,                                            # +-x, +-y, +-z
        [1, 0, 0], [0, 0, 1], [0, 0, -1], [1, 1, 1], [-1, 2, 3], [0, 0, 2],   # tiny
        [16, 16, 16], [64, -32, 100], [200, 300, 900],                         # short
        [big, big, big], [low, low, low], [big, low, 0], [low, 0, big],        # long
        [one, 1, 0], [one - 1, 0, 1], [11585, 11585, 0], [9459, 9459, 9459],    # ~unit
    ], dtype=np.int64)


def setup_corner_normals(setup):
    """Normals tied to a configuration: N = L, -L, H, -H, shortened copies,
    and normals perpendicular to L and to H (exactly, for an axis-aligned L
    or H: L.N = 0 and N.H = 0)."""
    L, H = np.array(setup.light, np.int64), np.array(setup.half, np.int64)
    rows = [L, -L, H, -H, L // 2, H // 2, L // 16, H // 3]
    for v in (L, H):
        rows.append(np.cross(v // 128, np.roll(v, 1) // 128))          # ~perpendicular
        rows.append(np.where(v == 0, NORMAL.one // 2, 0))                # exactly, if axis-aligned
    return np.clip(np.array(rows), NORMAL.raw_min, NORMAL.raw_max)


def normal_set(seed=3):
    """The test set of raw normals, (M, 3), M = 10,264: a dense set over
    the sphere, normals interpolated as a Phong rasterizer produces them
    (shorter than unit length), and the degenerate cases of
    :func:`corner_normals`.

    - 6,144 unit normals evenly spread over the sphere;
    - 2,048 points along the segment between two unit normals up to 120
      degrees apart (length down to 1/2), as edge interpolation gives;
    - 2,048 barycentric mixtures of three unit normals each within 45
      degrees of a random centre (length down to about 0.74);
    - 24 corner cases.
    """
    rng = np.random.default_rng(seed)
    sphere = _sphere(6144)
    a = _random_units(rng, 2048)
    b = _tilt(rng, a, math.radians(120))
    t = rng.uniform(0, 1, (2048, 1))
    edges = (1 - t) * a + t * b
    centre = _random_units(rng, 2048)
    corners = np.stack([_tilt(rng, centre, math.radians(45)) for _ in range(3)], axis=1)
    w = rng.dirichlet(np.ones(3), 2048)
    faces = np.einsum("mk,mkc->mc", w, corners)
    unit = NORMAL.quantize(np.concatenate([sphere, edges, faces]))
    return np.concatenate([unit, corner_normals()])


def lighting_set(count=8, seed=4):
    """``count`` random float lightings (:class:`hshade.model.scene.Lighting`):
    a light anywhere on the sphere, a viewer in the upper hemisphere, H =
    unit(L + V); ambient 0..0.3, diffuse 0..1.2, specular 0..1.2 per
    channel (above 1 the sum saturates); n log-uniform in 1..128 with the
    first two n = 1 and n = 128; T in 0.5..1."""
    rng = np.random.default_rng(seed)
    lightings = []
    for k in range(count):
        while True:
            L, V = _random_units(rng, 1)[0], _random_units(rng, 1)[0]
            V[2] = abs(V[2])
            if np.linalg.norm(L + V) > 0.1:
                break
        n = (1, 128)[k] if k < 2 else int(round(2 ** rng.uniform(0, 7)))
        ambient, diffuse, specular = (tuple(rng.uniform(0, top, 3)) for top in (0.3, 1.2, 1.2))
        lightings.append(Lighting(light=tuple(L), viewer=tuple(V), ambient=ambient,
                                  diffuse=diffuse, specular=specular, shininess=n,
                                  threshold=float(rng.uniform(0.5, 1.0))))
    return lightings


def setup_set(count=8, seed=4):
    """``count`` random configurations (:func:`lighting_set`, quantized by
    :meth:`LightSetup.from_lighting`) plus three named ones: light at the
    viewer on an axis (L = H = +z) with n = 1; an over-bright material that
    saturates (all coefficients near 2, n = 128); a black material (all
    coefficients 0).
    """
    setups = [LightSetup.from_lighting(lighting) for lighting in lighting_set(count, seed)]
    z = (0, 0, NORMAL.one)
    setups.append(LightSetup(light=z, half=z, ambient=[3277] * 3, diffuse=[22938] * 3,
                             specular=[16384] * 3, exponent=1, threshold=16384))
    tilt = quantize_unit(_unit(np.array([0.3, -0.2, 1.0])))
    setups.append(LightSetup(light=tilt, half=quantize_unit(_unit(tilt / NORMAL.one + [0, 0, 1])),
                             ambient=[COEF.raw_max] * 3, diffuse=[COEF.raw_max] * 3,
                             specular=[COEF.raw_max] * 3, exponent=128,
                             threshold=DOT.raw_max))
    setups.append(LightSetup(light=(0, NORMAL.one, 0), half=(0, 11585, 11585),
                             ambient=[0] * 3, diffuse=[0] * 3, specular=[0] * 3,
                             exponent=0, threshold=0))
    return setups


def setup_normals(normals, setup):
    """The test normals with the configuration's own corner cases added."""
    return np.concatenate([normals, setup_corner_normals(setup)])


# -- accuracy ---------------------------------------------------------------

#: Relative errors are taken where the ideal is at least this many LSBs.
REL_FLOOR_LSB = 16


def accuracy_domain(normals):
    """The normals the accuracy figures are taken on: length 1/16 to 1
    (1 + 2^-13, for the rounding of a unit normal). Outside it the unit is
    specified by its corner cases, not by a bound: the zero normal, tiny
    ones whose direction NORMAL cannot hold, and long ones that saturate
    DOT."""
    length = np.linalg.norm(normals / NORMAL.one, axis=1)
    return normals[(length >= 1 / 16) & (length <= 1 + 2 ** -13)]


def light_accuracy(normalize=True, cfg=None, *, setups=None, normals=None):
    """The model against float64 Eq. 1 over the test normals with every
    test configuration: ``{"max_abs_err", "max_rel_err", "samples", ...}``.

    Errors are in 8-bit LSBs (1/256) per channel; relative errors where
    the ideal is at least ``REL_FLOOR_LSB`` LSBs. The domain is every test
    normal of length 1/16 to 1 (1 + 2^-13, for the rounding of a unit
    normal): outside it the unit is specified by its corner cases, not by
    this bound (the zero normal, tiny ones whose direction NORMAL cannot
    hold, and long ones that saturate DOT). ``samples`` counts channel
    values.
    """
    cfg = LightConfig(normalize=normalize) if cfg is None else cfg
    setups = setup_set() if setups is None else setups
    base = normal_set() if normals is None else normals
    worst = {"max_abs_err": 0.0, "max_rel_err": 0.0, "samples": 0,
             "normalize": bool(cfg.normalize), "worst": None}
    total_err = 0.0
    for k, setup in enumerate(setups):
        normals_k = accuracy_domain(setup_normals(base, setup))
        got, _ = light(normals_k, setup, cfg)
        ideal, _ = light_ideal(normals_k, setup, normalize=cfg.normalize)
        err = np.abs(got - ideal)
        rel_mask = ideal >= REL_FLOOR_LSB
        rel = err[rel_mask] / ideal[rel_mask]
        total_err += err.sum()
        worst["samples"] += err.size
        if err.max() > worst["max_abs_err"]:
            m, c = np.unravel_index(np.argmax(err), err.shape)
            worst["max_abs_err"] = float(err.max())
            worst["worst"] = {"setup": k, "normal": [int(v) for v in normals_k[m]],
                              "channel": int(c), "got": int(got[m, c]),
                              "ideal": float(ideal[m, c]), "exponent": setup.exponent}
        if rel.size:
            worst["max_rel_err"] = max(worst["max_rel_err"], float(rel.max()))
    worst["mean_abs_err"] = float(total_err / worst["samples"])
    return worst


# -- end to end, against the float lighting -----------------------------------

#: Every exponent the ``exponent`` field allows but 0: (N.H)^0 is no
#: specular law.
FLOAT_EXPONENTS = range(1, 256)


def float_lightings():
    """The float lightings of :func:`light_float_accuracy`: the built-in
    scenes' default (:class:`hshade.model.scene.Lighting`) and the random
    ones of :func:`lighting_set`."""
    return [Lighting(), *lighting_set()]


def _float_eq1_by_n(normals, lighting, exponents, normalize):
    """float64 Eq. 1 of the raw ``normals`` under the float ``lighting`` (its
    unit L and H and its coefficients before any quantization), one (M, 3)
    array per exponent, and the float L.N."""
    n = _float_normals(normals, normalize)
    ln, nh = n @ np.asarray(lighting.L), n @ np.asarray(lighting.H)
    return [eq1(ln, nh, lighting.ambient, lighting.diffuse, lighting.specular, e)
            for e in exponents], ln


def _same_gate(normals, setup, float_ln):
    """The normals lit (L.N > 0) by the float L exactly where they are by
    the quantized one. On the terminator Eq. 1 with the gate is
    discontinuous (the specular term drops from ks (N.H)^n to 0): a normal
    whose L.N is within the rounding of L of 0 can fall on either side, a
    step of up to the whole specular term that no precision of the datapath
    removes, so it is counted apart, not as error."""
    ln, _, _ = dot_sums(normals, setup)
    return (ln > 0) == (float_ln > 0)


def light_float_accuracy(normalize=True, cfg=None, *, exponents=FLOAT_EXPONENTS,
                         lightings=None, normals=None):
    """The unit end to end from the host's float lighting: each lighting
    quantized by :meth:`LightSetup.from_lighting` with n replaced by each
    of ``exponents``, the model on the test normals (with the lighting's
    corner cases, in :func:`accuracy_domain`) against float64 Eq. 1 of the
    same normals with the float L, H and coefficients, in 8-bit LSBs.

    Unlike :func:`light_accuracy`, whose ideal takes the quantized L, H and
    coefficients, this counts their rounding as error. Normals on the
    terminator whose gate the rounding of L flips are left out and counted
    (``gate_flips``, normals per lighting summed; :func:`_same_gate`).
    Returns ``{"max_abs_err", "worst_n", "max_abs_err_by_n", "exponents",
    "samples", "gate_flips", "normalize", "worst"}``, ``max_abs_err_by_n``
    the largest error over every lighting, normal and channel at each
    exponent; ``samples`` counts channel values over every exponent."""
    cfg = LightConfig(normalize=normalize) if cfg is None else cfg
    lightings = float_lightings() if lightings is None else lightings
    base = normal_set() if normals is None else normals
    exponents = list(exponents)
    by_n = np.zeros(len(exponents))
    worst, samples, flipped = None, 0, 0
    for k, lighting in enumerate(lightings):
        setup = LightSetup.from_lighting(lighting)
        normals_k = accuracy_domain(setup_normals(base, setup))
        _, float_ln = _float_eq1_by_n(normals_k, lighting, [], cfg.normalize)
        same = _same_gate(normals_k, setup, float_ln)
        flipped += int((~same).sum())
        normals_k = normals_k[same]
        ideals, _ = _float_eq1_by_n(normals_k, lighting, exponents, cfg.normalize)
        for i, (e, ideal) in enumerate(zip(exponents, ideals)):
            got, _ = light(normals_k, replace(setup, exponent=e), cfg)
            err = np.abs(got - ideal)
            samples += err.size
            if err.max() > by_n[i]:
                by_n[i] = err.max()
            if worst is None or err.max() > worst["err"]:
                m, c = np.unravel_index(np.argmax(err), err.shape)
                worst = {"err": float(err.max()), "lighting": k, "exponent": e,
                         "normal": [int(v) for v in normals_k[m]], "channel": int(c),
                         "got": int(got[m, c]), "ideal": float(ideal[m, c])}
    top = int(np.argmax(by_n))
    return {"max_abs_err": float(by_n[top]), "worst_n": exponents[top],
            "max_abs_err_by_n": [float(v) for v in by_n], "exponents": exponents,
            "samples": samples, "gate_flips": flipped, "normalize": bool(cfg.normalize),
            "worst": worst}
