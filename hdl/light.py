"""The light unit: Eq. 1 of the paper for one normal, with six multipliers
shared over two cycles.

Per channel c, with the light colour folded into the material by the host::

    I_c = ambient_c + diffuse_c * max(L.N, 0) + specular_c * max(N.H, 0)^n

The unit is a global-stall pipeline: every register loads on one enable,
``advance = ~o.valid | o.ready``. Depths below count the steps of
``advance`` after a normal is accepted (``docs/light.md`` has the full
schedule):

- depth 0: the operands of six multiplications N_k * L_k and N_k * H_k
  into registers (the *dot phase*); depth 1: the products;
- depth 2: the two 3-input sums L.N and N.H, rounded and clamped to DOT in
  the same step (the rounding constant is a fourth term of the sum, so the
  limits are a sign bit and the bits above the result); depth 3: the flags
  back-facing (L.N <= 0) and highlight (N.H > T);
- depth 3 on: the power unit, (N.H)^n = 2^(n log2 N.H); with ``normalize``
  the logs of L.N, N.H and N.N, 2 log2(x / |N|) = 2 log2 x - log2 N.N, the
  scaling by n and two antilogs;
- depth C (odd): the operands of six multiplications diffuse_c * d and
  specular_c * s (the *colour phase*); C + 1: the products;
- depth C + 2: the three 3-input sums ambient + diffuse + specular, rounded
  off the guard bits and saturated; C + 3: the output.

Sharing: a phase bit toggles on every step and a normal is accepted only on
phase 0, so every item in flight sits at a depth of the parity of the phase.
The item at depth 0 (dot phase) and the item at depth C (colour phase, C
odd) are then never there on the same step: the six multipliers take the
dot operands on phase 0 and the colour operands on phase 1, and one set of
operand and product registers serves both consumers (depths 2 and C + 2).
With ``normalize`` the same parity rule lets one log2 take N.H and, a step
later, N.N; one exp2 the diffuse and then the specular log; one squarer y^2
and then z^2.
"""

from amaranth.hdl import Cat, Const, Module, Signal, Mux, Value, signed, unsigned
from amaranth.lib import wiring, stream
from amaranth.lib.data import ArrayLayout, StructLayout
from amaranth.lib.wiring import In, Out

from ..formats import (NORMAL, DOT, COEF, NORM_DOT, COLOR_SUM, INTENSITY,
                       LIGHT_MAX_EXPONENT, LightConfig)
from .arith import floor_at_min
from .dsp import registered_product
from .exp2 import EXP2_LATENCY, exp2_datapath
from .log2 import LOG2_LATENCY, log2_datapath
from .pipeline import Stage
from .power import POWER_LATENCY, SCALE_LOG_LATENCY, power_datapath, scale_log


__all__ = ["CONFIG_LAYOUT", "MULTIPLY_STEPS", "DOT_STEPS", "terms_depth", "colour_depth",
           "LightUnit"]

#: The ``config`` port: L and H (NORMAL, unit length), the per-channel
#: coefficients ambient = Ia*ka, diffuse = Il*kd, specular = Il*ks (COEF),
#: the specular exponent n and the H-test threshold T (DOT).
CONFIG_LAYOUT = StructLayout({
    "light": ArrayLayout(NORMAL.shape, 3),
    "half": ArrayLayout(NORMAL.shape, 3),
    "ambient": ArrayLayout(COEF.shape, 3),
    "diffuse": ArrayLayout(COEF.shape, 3),
    "specular": ArrayLayout(COEF.shape, 3),
    "exponent": unsigned(LIGHT_MAX_EXPONENT.bit_length()),
    "threshold": DOT.shape,
})

#: Steps of a multiplication: the operand registers, the product register.
MULTIPLY_STEPS = 2

#: Depth of the clamped dot products: the products, then their sums rounded
#: and clamped in one step.
DOT_STEPS = MULTIPLY_STEPS + 1


def terms_depth(*, normalize, shared):
    """Depth at which the diffuse and specular terms are ready.

    Plain: the power unit after the clamped dot products. Normalized: log2
    (shared: N.N enters the shared log2 a step after N.H, and is a step
    late anyway, from the squarer that takes z^2 after y^2), the subtraction
    of log2 N.N, the scaling by n, exp2 (shared: the specular log enters a
    step after the diffuse one, which waits for it).
    """
    if not normalize:
        return DOT_STEPS + POWER_LATENCY
    return DOT_STEPS + LOG2_LATENCY + shared + 1 + SCALE_LOG_LATENCY + EXP2_LATENCY


def colour_depth(normalize):
    """Depth C of the colour phase: the first odd depth at which the terms
    are ready in both builds (odd, so that it never meets the dot phase at
    depth 0; the same for both, so that ``per_cycle`` keeps the latency)."""
    return max(terms_depth(normalize=normalize, shared=s) for s in (False, True)) | 1


def _rounded_sum(terms, bits):
    """``terms[0] + terms[1] + terms[2] + 2**(bits - 1)``, exact, as two
    additions in parallel and one after them (two carry chains deep, as a
    plain 3-input sum): with the rounding constant in the sum, rounding and
    clamping it need no carry chain of their own (:func:`_clamp_rounded`)."""
    a, b, c = terms
    return (a + b) + (c + (1 << (bits - 1)))


def _clamp_parts(value, bits, hi):
    """``(x, over, under)`` of :func:`_clamp_rounded` before its
    multiplexers: the bits of ``floor(value / 2**bits)`` in ``hi``'s width,
    whether it lies above ``hi`` and whether below 0 (never both)."""
    width = hi.bit_length()
    assert hi == (1 << width) - 1, hi
    value = Value.cast(value)
    under = value[-1] if value.shape().signed else Const(0, 1)
    return value[bits:bits + width], value[bits + width:].any() & ~under, under


def _clamp_rounded(value, bits, hi):
    """``floor(value / 2**bits)`` limited to ``0..hi``, ``hi + 1`` a power
    of two, for a ``value`` from :func:`_rounded_sum`: so ``round(sum /
    2**bits)`` clamped, and a sign bit and the bits above ``hi``, not
    comparisons, decide the limits."""
    x, over, under = _clamp_parts(value, bits, hi)
    return Mux(under, 0, Mux(over, hi, x))


class LightUnit(wiring.Component):
    """The light unit: Eq. 1 and the H-test flag for one normal per two
    cycles (six multipliers), or per cycle (twelve).

    Parameters (keyword-only; see :class:`hshade.formats.LightConfig`)
    ----------
    per_cycle : bool
        Twelve multipliers and one normal per cycle instead of six shared
        over two cycles. The results and the latency are the same.
    normalize : bool
        Divide L.N and N.H by |N| in log space (for interpolated normals).
    tag_width : int
        Width of the ``tag`` carried from ``i`` to ``o`` untouched; 0 leaves
        the field out of both payloads.
    table_size, log_frac, mant_frac : the log2 and exp2 precision.

    Members
    -------
    i : In(stream.Signature(StructLayout({"normal": ArrayLayout(NORMAL.shape, 3),
                                          "tag": unsigned(tag_width)})))
    o : Out(stream.Signature(StructLayout({"rgb": ArrayLayout(unsigned(8), 3),
                                           "highlight": 1, "tag": unsigned(tag_width)})))
        ``highlight`` is the H-test flag N.H > T (Eq. 2) of the exact,
        unnormalized N.H.
    setup : In(CONFIG_LAYOUT)
        (Not `config`, a Verilog keyword.) Held stable by the user from the first input that uses it until its
        last output.
    """
    def __init__(self, *, per_cycle=False, normalize=False, tag_width=0, table_size=64,
                 log_frac=16, mant_frac=18):
        self.cfg = cfg = LightConfig(per_cycle=per_cycle, normalize=normalize,
                                     tag_width=tag_width, table_size=table_size,
                                     log_frac=log_frac, mant_frac=mant_frac)
        super().__init__({
            "i": In(stream.Signature(self.in_layout(cfg))),
            "o": Out(stream.Signature(self.out_layout(cfg))),
            "setup": In(CONFIG_LAYOUT),
        })

    @staticmethod
    def in_layout(cfg):
        fields = {"normal": ArrayLayout(NORMAL.shape, 3)}
        if cfg.tag_width:
            fields["tag"] = unsigned(cfg.tag_width)
        return StructLayout(fields)

    @staticmethod
    def out_layout(cfg):
        fields = {"rgb": ArrayLayout(INTENSITY.shape, 3), "highlight": 1}
        if cfg.tag_width:
            fields["tag"] = unsigned(cfg.tag_width)
        return StructLayout(fields)

    @property
    def latency(self):
        """Cycles from an accepted normal to its output, with no stall."""
        return colour_depth(self.cfg.normalize) + MULTIPLY_STEPS + 1

    @property
    def initiation_interval(self):
        """Cycles between accepted normals at full rate."""
        return 1 if self.cfg.per_cycle else 2

    @property
    def _dot_bits(self):
        """The fractional bits the inner products' sums are rounded off:
        to DOT, or to NORM_DOT with ``normalize``. One choice for the
        rounding constant in the sums and for their clamps."""
        cfg = self.cfg
        return cfg.norm_round_bits if cfg.normalize else cfg.dot_round_bits

    # -- the blocks ---------------------------------------------------------

    def _multipliers(self, stage, phase, dot_ops, colour_ops, platform):
        """The products of ``dot_ops`` and of ``colour_ops`` (lists of six
        operand pairs), one step later: ``(dot_products, colour_products)``.

        Shared: six multipliers whose operands are selected by ``phase``
        (0: dot, 1: colour) and one product register for both. Per cycle:
        six of each. Either way the operands are registered first, so that a
        multiplier (a DSP block) runs from register to register: the
        products are ready two steps after the operands.
        """
        def product(a, b, name, shape=None):
            return registered_product(stage, a, b, name=name, shape=shape, platform=platform)

        if self.cfg.per_cycle:
            return ([product(a, b, f"dot{k}") for k, (a, b) in enumerate(dot_ops)],
                    [product(a, b, f"colour{k}") for k, (a, b) in enumerate(colour_ops)])
        shape = signed(self.cfg.product_width)
        shared = [product(Mux(phase, ca, da), Mux(phase, cb, db), f"mul{k}", shape)
                  for k, ((da, db), (ca, cb)) in enumerate(zip(dot_ops, colour_ops))]
        return shared, shared

    def _plain_terms(self, stage, ln, nh):
        """From the rounded sums at depth ``DOT_STEPS - 1`` (comb): the
        diffuse and specular terms (DOT) at ``terms_depth``. Each sum is
        registered as its bits and limit flags (:meth:`_dot_parts`): N.H's
        clamp is applied inside the power unit's log2, L.N's at the end of
        its delay line, so no multiplexer sits between a sum and its
        registers (sum and clamp in one step were 9.8 ns on an ECP5)."""
        cfg = self.cfg
        ln_parts = self._dot_parts(stage, ln, DOT, "ln_dot")
        x, over, under = self._dot_parts(stage, nh, DOT, "nh_dot")
        # depth DOT_STEPS: the power unit
        spec = power_datapath(cfg.power, stage, x, self.setup.exponent, name="pow",
                              n_held=True, over=over, under=under)
        held = stage.delay(Cat(*ln_parts), POWER_LATENCY, name="diffuse")
        ln_x, ln_over, ln_under = held[:DOT.width], held[DOT.width], held[DOT.width + 1]
        return Mux(ln_under, 0, Mux(ln_over, DOT.raw_max, ln_x)), spec

    def _dot_parts(self, stage, value, fmt, name):
        """A sum rounded to ``fmt`` (DOT or NORM_DOT), registered: its bits
        and its two limit flags (``over``, ``under``: see
        :func:`_clamp_parts`), for the clamp to be applied later."""
        x, over, under = _clamp_parts(value, self._dot_bits, fmt.raw_max)
        return (stage.reg(x, name=name, shape=fmt.shape),
                stage.reg(over, name=f"{name}_over"), stage.reg(under, name=f"{name}_under"))

    def _norm_log2(self, stage, parts, name):
        x, over, under = parts
        return log2_datapath(self.cfg.norm_log2, stage, x, over=over, under=under, name=name)

    def _normalized_terms(self, m, stage, phase, normal, ln, nh, platform):
        """From the normal (depth 0) and the rounded sums (depth ``DOT_STEPS
        - 1``, comb): the normalized diffuse and specular terms (DOT) at
        ``terms_depth``.

        ``lane(a, b, depth_a)`` selects ``a`` on the steps where the item at
        ``depth_a`` is there, and ``b`` (one step deeper) on the others.
        """
        cfg = self.cfg
        shared = not cfg.per_cycle

        def lane(a, b, depth_a, name, shape):
            sel = Signal(shape, name=name)
            m.d.comb += sel.eq(Mux(phase if depth_a % 2 else ~phase, a, b))
            return sel

        # N.N: three squarers, or two: x^2, and y^2 then z^2 a step later;
        # like the shared multipliers, each squares a register
        def square(x, name):
            return registered_product(stage, x, x, name=name, platform=platform)

        if shared:
            z1 = stage.reg(normal[2], name="normal_z1")
            # y of the item at depth 1, or z of the one at depth 2
            sq_yz = square(lane(normal[1], z1, 0, "square_yz_in", NORMAL.shape),
                           "square_yz")                                    # y^2 at depth 2
            # x^2 + y^2 + the rounding constant while z^2 is squared, so
            # that N.N at depth 3 is one addition, not a three-input sum
            xy = stage.reg(square(normal[0], "square_x") + sq_yz + (1 << (self._dot_bits - 1)),
                           name="square_xy")
            nn = xy + sq_yz                                                # depth 3
        else:
            squares = [square(normal[k], f"square{k}") for k in range(3)]
            nn = _rounded_sum(squares, self._dot_bits)                     # depth 2
        # log2 of L.N, N.H (depth DOT_STEPS) and N.N (DOT_STEPS + shared)
        log_ln, zero_ln = self._norm_log2(
            stage, self._dot_parts(stage, ln, NORM_DOT, "ln_norm"), "ln_log2")
        if shared:
            # one set of registers takes N.H, then N.N: the selection sits
            # after the sums (not before them, where the phase bit's long
            # wires were the whole module's critical path), and the clamps
            # in the log2, after its leading-one detector
            parts = [lane(a, b, DOT_STEPS - 1, f"nh_nn_norm_in{k}", shape)
                     for k, (a, b, shape) in enumerate(zip(
                         _clamp_parts(nh, self._dot_bits, NORM_DOT.raw_max),
                         _clamp_parts(nn, self._dot_bits, NORM_DOT.raw_max),
                         (NORM_DOT.shape, 1, 1)))]
            parts = [stage.reg(p, name=f"nh_nn_norm{suffix}")
                     for p, suffix in zip(parts, ("", "_over", "_under"))]
            log_x, zero_x = self._norm_log2(stage, parts, "nh_nn_log2")
            # N.H's log a step after it left, N.N's as it leaves; L.N's waits
            log_nh, zero_nh = (stage.reg(log_x, name="nh_log_d"),
                               stage.reg(zero_x, name="nh_zero_d"))
            log_nn, zero_nn = log_x, zero_x
            log_ln, zero_ln = (stage.reg(log_ln, name="ln_log_d"),
                               stage.reg(zero_ln, name="ln_zero_d"))
        else:
            log_nh, zero_nh = self._norm_log2(
                stage, self._dot_parts(stage, nh, NORM_DOT, "nh_norm"), "nh_log2")
            log_nn, zero_nn = self._norm_log2(
                stage, self._dot_parts(stage, nn, NORM_DOT, "nn_norm"), "nn_log2")
        # 2 log2(x / |N|) = 2 log2 x - log2 N.N, log_frac + 1 fraction bits,
        # clamped where the antilog is 0 anyway
        shape = signed(cfg.norm_exp2.in_width)
        d_l = (log_ln << 1) - log_nn
        d_h = (log_nh << 1) - log_nn
        # (norm_floor is the least value of the shape: the floors test the
        # differences' top bits, and d_l > 0 compares their operands, so that
        # no comparison waits for a subtraction)
        assert cfg.norm_floor == -(1 << (shape.width - 1))
        y_d = stage.reg(Mux((log_ln << 1) > log_nn, 0, floor_at_min(d_l, shape.width)),
                        name="diffuse_log", shape=shape)
        d_h = stage.reg(floor_at_min(d_h, shape.width), name="specular_log_x", shape=shape)
        zero_d = stage.reg(zero_ln | zero_nn, name="diffuse_zero")
        zero_s = stage.reg(zero_nh | zero_nn, name="specular_zero")
        # n times (the power unit's scaling), then the antilogs
        # (n is held stable, like all of setup: one register, beside the
        # scaling's multiplier)
        y_s = scale_log(cfg.norm_power, stage, d_h,
                        stage.reg(self.setup.exponent, name="specular_n"), name="specular")
        spec_in = DOT_STEPS + LOG2_LATENCY + shared + 1 + SCALE_LOG_LATENCY   # depth of y_s
        zero_d = stage.delay(zero_d, SCALE_LOG_LATENCY + EXP2_LATENCY, name="diffuse_zero")
        zero_s = stage.delay(zero_s, SCALE_LOG_LATENCY + EXP2_LATENCY, name="specular_zero")
        if shared:
            y_d = stage.delay(y_d, SCALE_LOG_LATENCY - 1, name="diffuse_log")
            y = lane(y_d, y_s, spec_in - 1, "exp2_in", shape)
            value, _ = exp2_datapath(cfg.norm_exp2, stage, y, name="exp2")
            d_value, s_value = stage.reg(value, name="diffuse_value"), value
        else:
            y_d = stage.delay(y_d, SCALE_LOG_LATENCY, name="diffuse_log")
            d_value, _ = exp2_datapath(cfg.norm_exp2, stage, y_d, name="diffuse_exp2")
            s_value, _ = exp2_datapath(cfg.norm_exp2, stage, y_s, name="specular_exp2")
        return Mux(zero_d, 0, d_value), Mux(zero_s, 0, s_value)

    def elaborate(self, platform):
        cfg = self.cfg
        m = Module()
        advance = Signal()
        m.d.comb += advance.eq(~self.o.valid | self.o.ready)
        stage = Stage(m, advance, platform=platform)
        config = self.setup

        # the phase: 0 on the steps where a normal may enter (the dot phase)
        if cfg.per_cycle:
            phase = 0
            accept = advance
        else:
            phase = Signal()
            with m.If(advance):
                m.d.sync += phase.eq(~phase)
            accept = advance & ~phase
        m.d.comb += self.i.ready.eq(accept)

        # the colour phase's operands, driven below, once they exist
        c_depth = colour_depth(cfg.normalize)
        coef = [Signal(COEF.shape, name=f"colour{k}_coef") for k in range(6)]
        term = [Signal(DOT.shape, name=f"colour{k}_term") for k in range(6)]

        # depth 0: the six multiplications of the inner products (products at 2)
        normal = self.i.payload.normal
        dot_ops = ([(normal[k], config.light[k]) for k in range(3)]
                   + [(normal[k], config.half[k]) for k in range(3)])
        dot_p, col_p = self._multipliers(stage, phase, dot_ops, list(zip(coef, term)), platform)

        # depth 2: the inner products' sums, rounded (in the format the terms
        # take) and clamped in the step after the products. The flags, a
        # step later, compare the rounded sums with the rounding constant
        # added to their limits.
        bits = self._dot_bits
        half = 1 << (bits - 1)
        ln, nh = _rounded_sum(dot_p[:3], bits), _rounded_sum(dot_p[3:], bits)
        ln_r = stage.reg(ln, name="ln_sum")
        nh_r = stage.reg(nh, name="nh_sum")
        back = stage.reg(ln_r <= half, name="back")                       # L.N <= 0
        highlight = stage.reg(nh_r > (config.threshold << cfg.dot_round_bits) + half,
                              name="highlight")                           # N.H > T
        if cfg.normalize:
            diffuse, spec = self._normalized_terms(m, stage, phase, normal, ln, nh, platform)
        else:
            diffuse, spec = self._plain_terms(stage, ln, nh)
        # to the colour phase
        pad = c_depth - terms_depth(normalize=cfg.normalize, shared=not cfg.per_cycle)
        diffuse = stage.delay(diffuse, pad, name="diffuse_pad")
        spec = stage.delay(spec, pad, name="specular_pad")
        back = stage.delay(back, c_depth - (DOT_STEPS + 1), name="back")
        spec = Mux(back, 0, spec)        # back-facing: no specular term

        # depth C: the colour phase's six multiplications (products at C + 2)
        for k in range(3):
            m.d.comb += [coef[k].eq(config.diffuse[k]), term[k].eq(diffuse),
                         coef[3 + k].eq(config.specular[k]), term[3 + k].eq(spec)]

        # depth C + 2: ambient + diffuse + specular (COLOR_SUM), rounded off
        # the guard bits and saturated, in one step. The ambient term plus
        # the rounding constant is held in a register (setup is held stable):
        # added in the sum, it was a carry chain of its own before the sum's
        width = COEF.width + DOT.width
        amb_shift = COLOR_SUM.frac_bits - COEF.frac_bits
        rgb = []
        for k in range(3):
            ambient = stage.reg((config.ambient[k] << amb_shift)
                                + (1 << (cfg.out_round_bits - 1)), name=f"ambient{k}")
            total = (col_p[k][:width] + col_p[3 + k][:width]) + ambient
            rgb.append(stage.reg(_clamp_rounded(total, cfg.out_round_bits, INTENSITY.raw_max),
                                 name=f"rgb{k}", shape=INTENSITY.shape))

        # the outputs, the flag, the tag and the valid bits
        latency = self.latency
        for k in range(3):
            m.d.comb += self.o.payload.rgb[k].eq(rgb[k])
        m.d.comb += self.o.payload.highlight.eq(
            stage.delay(highlight, latency - (DOT_STEPS + 1), name="highlight"))
        if cfg.tag_width:
            m.d.comb += self.o.payload.tag.eq(stage.delay(self.i.payload.tag, latency, name="tag"))
        taken = self.i.valid if cfg.per_cycle else self.i.valid & ~phase
        m.d.comb += self.o.valid.eq(stage.delay(taken, latency, name="valid",
                                                   control=True))
        return m
