"""The light unit: Eq. 1 of the paper for one normal, with six multipliers
shared over two cycles.

Per channel c, with the light colour folded into the material by the host::

    I_c = ambient_c + diffuse_c * max(L.N, 0) + specular_c * max(N.H, 0)^n

The unit is a global-stall pipeline: every register loads on one enable,
``advance = ~o.valid | o.ready``, built with :class:`~hshade.hdl.pipeline.
Stage`, which places every value at its step and computes the depths and
the latency. Depths below are the steps of ``advance`` after a normal is
accepted at which the logic described reads its values (``hshade schedule
--unit light`` prints every step and its registers):

- depth 0: the operands of six multiplications N_k * L_k and N_k * H_k
  into registers (the *dot phase*, step ``dot``); depth 1: the products;
- depth 2: the two 3-input sums L.N and N.H, rounded and clamped to DOT in
  the same step (``sums``; the rounding constant is a fourth term of the
  sum, so the limits are a sign bit and the bits above the result); depth
  3: the flags back-facing (L.N <= 0) and highlight (N.H > T);
- depth 3 on: the power unit, (N.H)^n = 2^(n log2 N.H); with ``normalize``
  the logs of L.N, N.H and N.N, 2 log2(x / |N|) = 2 log2 x - log2 N.N, the
  scaling by n and two antilogs;
- depth C (odd, :func:`colour_depth`): the operands of six multiplications
  diffuse_c * d and specular_c * s (the *colour phase*, ``colour``); C +
  1: the products;
- depth C + 2: the three 3-input sums ambient + diffuse + specular, rounded
  off the guard bits and saturated (``colour_sums``); C + 3: the output.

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

from dataclasses import replace
from functools import lru_cache

from amaranth.hdl import Cat, Const, Module, Signal, Mux, Value, signed, unsigned
from amaranth.lib import wiring, stream
from amaranth.lib.data import ArrayLayout, StructLayout
from amaranth.lib.wiring import In, Out

from ..formats import (NORMAL, DOT, COEF, NORM_DOT, COLOR_SUM, INTENSITY,
                       LIGHT_MAX_EXPONENT, LightConfig)
from .arith import floor_at_min
from .dsp import registered_product
from .exp2 import exp2_datapath
from .log2 import log2_datapath
from .pipeline import Stage, built_latency, can_take, measure
from .power import power_datapath, scale_log


__all__ = ["CONFIG_LAYOUT", "terms_depth", "colour_depth", "LightUnit"]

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


@lru_cache(maxsize=None)
def terms_depth(cfg):
    """The depth (step) at which the diffuse and specular terms of a
    :class:`~hshade.formats.LightConfig`'s build are ready: the unit's dot
    phase and terms built on a throw-away module
    (:func:`~hshade.hdl.pipeline.measure`), once per configuration."""
    def build(m):
        stage = Stage(m, Signal(name="advance"))
        normal = stage.mark(Signal(ArrayLayout(NORMAL.shape, 3), name="normal"), 0)
        path = _Datapath(cfg, m, stage, Signal(name="phase"), Signal(CONFIG_LAYOUT), None)
        diffuse, spec, _, _, _ = path.front(normal)
        stage.outputs({"diffuse": diffuse, "specular": spec})
        return stage
    return measure(build).latency


def colour_depth(cfg):
    """Depth C of the colour phase: the first odd depth at which the terms
    are ready in both builds (odd, so that it never meets the dot phase at
    depth 0; the same for both, so that ``per_cycle`` keeps the latency)."""
    return max(terms_depth(replace(cfg, per_cycle=pc)) for pc in (False, True)) | 1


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


class _Datapath:
    """The light unit's pipeline on a :class:`~hshade.hdl.pipeline.Stage`:
    :meth:`front` (the dot phase and the terms) and :meth:`colour_phase`.
    Apart from the component so that :func:`terms_depth` can build the
    front alone.

    ``phase`` is 0 on the steps where a normal may enter; ``config`` a view
    of :data:`CONFIG_LAYOUT`, held stable while items are in flight.
    """
    def __init__(self, cfg, m, stage, phase, config, platform):
        self.cfg, self.m, self.stage, self.phase, self.config = cfg, m, stage, phase, config
        self.platform = platform
        self.shared = not cfg.per_cycle
        # the fractional bits the inner products' sums are rounded off: to
        # DOT, or to NORM_DOT with normalize (the rounding constant in the
        # sums and their clamps)
        self.bits = cfg.norm_round_bits if cfg.normalize else cfg.dot_round_bits
        # the colour phase's operands, driven once the terms exist
        self.coef = [Signal(COEF.shape, name=f"colour{k}_coef") for k in range(6)]
        self.term = [Signal(DOT.shape, name=f"colour{k}_term") for k in range(6)]

    def product(self, a, b, name, shape=None):
        """``a * b`` from operand registers (this step) into a product
        register (the next): a multiplier (a DSP block) from register to
        register."""
        return registered_product(self.stage, a, b, name=name, shape=shape,
                                  platform=self.platform)

    def lane(self, a, b, name, shape):
        """``a`` on the steps where its item is there, ``b`` (of the item one
        step deeper) on the others: one resource for both, its result for
        ``b`` a step after ``a``'s (:meth:`Stage.share`)."""
        stage = self.stage
        depth = stage.step_of(a, what=name)
        if stage.step_of(b, what=name) != depth + 1:
            raise ValueError(f"{name}: a lane's second value must be one step after its first")
        sel = Signal(shape, name=stage.full_name(name))
        self.m.d.comb += sel.eq(Mux(self.phase if depth % 2 else ~self.phase, a, b))
        return stage.mark(sel, depth)

    # -- the dot phase ------------------------------------------------------

    def front(self, normal):
        """From the normal (step 0): ``(diffuse, specular, back, highlight,
        products)``, the terms (DOT), the two flags and the six multipliers'
        products (for the shared colour phase)."""
        stage, config, normalize = self.stage, self.config, self.cfg.normalize
        dot_ops = ([(normal[k], config.light[k]) for k in range(3)]
                   + [(normal[k], config.half[k]) for k in range(3)])
        with stage.step("dot"):
            products = self.dot_products(dot_ops)
            squares = self.squares(normal) if normalize else None
        # the inner products' sums, rounded (in the format the terms take)
        ln, nh = _rounded_sum(products[:3], self.bits), _rounded_sum(products[3:], self.bits)
        with stage.step("sums"):
            ln_r, nh_r = stage.reg(ln, name="ln_sum"), stage.reg(nh, name="nh_sum")
            parts = (self.norm_parts(ln, nh, squares) if normalize
                     else (self.dot_parts(ln, DOT, "ln_dot"), self.dot_parts(nh, DOT, "nh_dot")))
        # the flags compare the rounded sums with the rounding constant
        # added to their limits
        half = 1 << (self.bits - 1)
        with stage.step("flags"):
            back = stage.reg(ln_r <= half, name="back")                          # L.N <= 0
            highlight = stage.reg(nh_r > (config.threshold << self.cfg.dot_round_bits) + half,
                                  name="highlight")                              # N.H > T
        terms = self.normalized_terms(*parts) if normalize else self.plain_terms(*parts)
        return (*terms, back, highlight, products)

    def dot_products(self, dot_ops):
        """The products of ``dot_ops`` (six operand pairs). Shared: six
        multipliers whose operands are selected by the phase (0: dot, 1:
        colour), one set of operand and product registers for both
        phases."""
        if not self.shared:
            return [self.product(a, b, f"mul{k}") for k, (a, b) in enumerate(dot_ops)]
        shape = signed(self.cfg.product_width)
        phase = self.phase
        return [self.product(Mux(phase, ca, da), Mux(phase, cb, db), f"mul{k}", shape)
                for k, ((da, db), ca, cb) in enumerate(zip(dot_ops, self.coef, self.term))]

    def dot_parts(self, value, fmt, name):
        """A sum rounded to ``fmt`` (DOT or NORM_DOT), registered: its bits
        and its two limit flags (``over``, ``under``: see
        :func:`_clamp_parts`), for the clamp to be applied later."""
        x, over, under = _clamp_parts(value, self.bits, fmt.raw_max)
        stage = self.stage
        return (stage.reg(x, name=name, shape=fmt.shape),
                stage.reg(over, name=f"{name}_over"), stage.reg(under, name=f"{name}_under"))

    # -- the plain terms ----------------------------------------------------

    def plain_terms(self, ln_parts, nh_parts):
        """From the rounded sums' parts: the diffuse and specular terms
        (DOT). N.H's clamp is applied inside the power unit's log2, L.N's at
        the end of its delay line, so no multiplexer sits between a sum and
        its registers (docs/light.md)."""
        stage = self.stage
        x, over, under = nh_parts
        spec = power_datapath(self.cfg.power, stage, x, self.config.exponent, name="pow",
                              n_held=True, over=over, under=under)
        held = stage.at(Cat(*ln_parts), stage.step_of(spec), name="diffuse")
        ln_x, ln_over, ln_under = held[:DOT.width], held[DOT.width], held[DOT.width + 1]
        return Mux(ln_under, 0, Mux(ln_over, DOT.raw_max, ln_x)), spec

    # -- the normalized terms -----------------------------------------------

    def squares(self, normal):
        """N.N's squares, in the dot step: three squarers, or two (x^2, and
        y^2 then z^2 a step later); like the shared multipliers, each
        squares a register."""
        stage = self.stage

        def square(x, name):
            return registered_product(stage, x, x, name=name, platform=self.platform)
        if not self.shared:
            return [square(normal[k], f"square{k}") for k in range(3)]
        z1 = stage.reg(normal[2], name="normal_z1")
        # y of the item at depth 0, or z of the one at depth 1
        sq_yz = square(self.lane(normal[1], z1, "square_yz_in", NORMAL.shape), "square_yz")
        return [square(normal[0], "square_x"), sq_yz]

    def norm_parts(self, ln, nh, squares):
        """In the sums' step: the parts (:meth:`dot_parts`) of L.N, N.H and
        N.N for the log2s: ``(ln, nh, nn)``, or ``(ln, nh_nn)`` shared, one
        set of registers that takes N.H, then N.N a step later."""
        stage = self.stage
        ln_parts = self.dot_parts(ln, NORM_DOT, "ln_norm")
        if not self.shared:
            nn = _rounded_sum(squares, self.bits)
            return (ln_parts, self.dot_parts(nh, NORM_DOT, "nh_norm"),
                    self.dot_parts(nn, NORM_DOT, "nn_norm"))
        # x^2 + y^2 + the rounding constant while z^2 is squared, so that
        # N.N a step later is one addition, not a three-input sum
        sq_x, sq_yz = squares
        xy = stage.reg(sq_x + sq_yz + (1 << (self.bits - 1)), name="square_xy")
        nn = xy + stage.share(sq_yz, stage.step_of(xy), name="square_z")
        # the selection sits after the sums (not before them, where the
        # phase bit's long wires were the whole module's critical path),
        # and the clamps in the log2, after its leading-one detector
        lanes = [self.lane(a, b, f"nh_nn_norm_in{k}", shape)
                 for k, (a, b, shape) in enumerate(zip(
                     _clamp_parts(nh, self.bits, NORM_DOT.raw_max),
                     _clamp_parts(nn, self.bits, NORM_DOT.raw_max),
                     (NORM_DOT.shape, 1, 1)))]
        return ln_parts, tuple(stage.reg(p, name=f"nh_nn_norm{suffix}")
                               for p, suffix in zip(lanes, ("", "_over", "_under")))

    def norm_log2(self, parts, name):
        x, over, under = parts
        return log2_datapath(self.cfg.norm_log2, self.stage, x, over=over, under=under,
                             name=name)

    def norm_logs(self, ln_parts, *parts):
        """``(log, zero)`` of L.N, N.H and N.N, at one step. Shared: N.H's
        and N.N's from one log2, N.N's a step behind N.H's; L.N's waits."""
        stage = self.stage
        ln = self.norm_log2(ln_parts, "ln_log2")
        if not self.shared:
            nh_parts, nn_parts = parts
            return ln, self.norm_log2(nh_parts, "nh_log2"), self.norm_log2(nn_parts, "nn_log2")
        log_x, zero_x = self.norm_log2(parts[0], "nh_nn_log2")
        at = stage.step_of(log_x) + 1
        nn = stage.share(log_x, at, name="nn_log"), stage.share(zero_x, at, name="nn_zero")
        return (tuple(stage.at(v, at) for v in ln),
                (stage.at(log_x, at), stage.at(zero_x, at)), nn)

    def normalized_terms(self, ln_parts, *parts):
        """The normalized diffuse and specular terms (DOT):
        2 log2(x / |N|) = 2 log2 x - log2 N.N (``log_frac + 1`` fraction
        bits), clamped where the antilog is 0 anyway; n times the
        specular one; the antilogs."""
        cfg, stage = self.cfg, self.stage
        (log_ln, zero_ln), (log_nh, zero_nh), (log_nn, zero_nn) = self.norm_logs(ln_parts, *parts)
        shape = signed(cfg.norm_exp2.in_width)
        # (norm_floor is the least value of the shape: the floors test the
        # differences' top bits, and d_l > 0 compares their operands, so that
        # no comparison waits for a subtraction)
        assert cfg.norm_floor == -(1 << (shape.width - 1))
        with stage.step("normalize"):
            d_l, d_h = (log_ln << 1) - log_nn, (log_nh << 1) - log_nn
            y_d = stage.reg(Mux((log_ln << 1) > log_nn, 0, floor_at_min(d_l, shape.width)),
                            name="diffuse_log", shape=shape)
            d_h = stage.reg(floor_at_min(d_h, shape.width), name="specular_log_x", shape=shape)
            zero_d = stage.reg(zero_ln | zero_nn, name="diffuse_zero")
            zero_s = stage.reg(zero_nh | zero_nn, name="specular_zero")
        # n is held stable, like all of setup: one register, beside the
        # scaling's multiplier
        y_s = scale_log(cfg.norm_power, stage, d_h, stage.reg(self.config.exponent,
                                                                name="specular_n"),
                        name="specular")
        d_value, s_value = self.antilogs(y_d, y_s, shape)
        return (Mux(stage.at(zero_d, stage.step_of(d_value)), 0, d_value),
                Mux(stage.at(zero_s, stage.step_of(s_value)), 0, s_value))

    def antilogs(self, y_d, y_s, shape):
        """2^y of the diffuse and the specular log, at one step. Shared:
        one exp2 takes the diffuse log and, a step later, the specular one;
        the diffuse result waits for the specular one."""
        stage, exp2_cfg = self.stage, self.cfg.norm_exp2
        if not self.shared:
            y_d = stage.at(y_d, stage.step_of(y_s))
            return (exp2_datapath(exp2_cfg, stage, y_d, name="diffuse_exp2")[0],
                    exp2_datapath(exp2_cfg, stage, y_s, name="specular_exp2")[0])
        y = self.lane(stage.at(y_d, stage.step_of(y_s) - 1), y_s, "exp2_in", shape)
        value, _ = exp2_datapath(exp2_cfg, stage, y, name="exp2")
        s_value = stage.share(value, stage.step_of(value) + 1, name="specular_value")
        return stage.at(value, stage.step_of(s_value)), s_value

    # -- the colour phase -----------------------------------------------------

    def colour_phase(self, depth, diffuse, spec, back, products):
        """From the terms and the back-facing flag, at ``depth``: the three
        channels (INTENSITY)."""
        stage, config, cfg = self.stage, self.config, self.cfg
        diffuse = stage.at(diffuse, depth, name="diffuse_term")
        spec = Mux(stage.at(back, depth), 0,                # back-facing: no specular term
                   stage.at(spec, depth, name="specular_term"))
        for k in range(3):
            self.m.d.comb += [self.coef[k].eq(config.diffuse[k]), self.term[k].eq(diffuse),
                              self.coef[3 + k].eq(config.specular[k]), self.term[3 + k].eq(spec)]
        with stage.step("colour", at=depth + 1):
            products = self.colour_products(depth, products)
        # ambient + diffuse + specular (COLOR_SUM), rounded off the guard
        # bits and saturated, in one step. The ambient term plus the
        # rounding constant is held in a register (setup is held stable):
        # added in the sum, it was a carry chain of its own before the sum's
        width = COEF.width + DOT.width
        amb_shift = COLOR_SUM.frac_bits - COEF.frac_bits
        rgb = []
        with stage.step("colour_sums"):
            for k in range(3):
                ambient = stage.reg((config.ambient[k] << amb_shift)
                                    + (1 << (cfg.out_round_bits - 1)), name=f"ambient{k}")
                total = (products[k][:width] + products[3 + k][:width]) + ambient
                rgb.append(stage.reg(_clamp_rounded(total, cfg.out_round_bits, INTENSITY.raw_max),
                                     name=f"rgb{k}", shape=INTENSITY.shape))
        return rgb

    def colour_products(self, depth, dot_products):
        """The colour phase's six products, of operands at ``depth``.
        Shared: the dot phase's multipliers, whose operands the phase
        selects, so their product registers hold the colour products as
        many steps after ``depth`` as the dot products are after the
        normal. Per cycle: six multipliers of their own."""
        stage = self.stage
        if not self.shared:
            return [self.product(stage.mark(c, depth), stage.mark(t, depth), f"mul{k}")
                    for k, (c, t) in enumerate(zip(self.coef, self.term))]
        lag = stage.step_of(dot_products[0])
        return [stage.share(p, depth + lag, name=f"mul{k}_prod")
                for k, p in enumerate(dot_products)]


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
        """Cycles from an accepted normal to its output, with no stall: the
        step of the outputs, from a build on a throw-away module
        (:func:`~hshade.hdl.pipeline.built_latency`)."""
        return built_latency(self)

    @property
    def initiation_interval(self):
        """Cycles between accepted normals at full rate."""
        return 1 if self.cfg.per_cycle else 2

    def _phase(self, m, advance):
        """``(phase, accept)``: the phase, 0 on the steps where a normal may
        enter (the dot phase), toggled on every step of the two-cycle
        build; and when a normal is taken."""
        if self.cfg.per_cycle:
            return Const(0, 1), advance
        phase = Signal()
        with m.If(advance):
            m.d.sync += phase.eq(~phase)
        return phase, advance & ~phase

    def build(self, m, platform):
        """Build the unit into ``m``; return its
        :class:`~hshade.hdl.pipeline.Stage`."""
        cfg = self.cfg
        advance = Signal()
        m.d.comb += advance.eq(can_take(self.o))
        stage = Stage(m, advance, platform=platform)
        phase, accept = self._phase(m, advance)
        m.d.comb += self.i.ready.eq(accept)
        payload = stage.mark(self.i.payload, 0)
        taken = stage.mark(self.i.valid, 0) & ~phase

        path = _Datapath(cfg, m, stage, phase, self.setup, platform)
        diffuse, spec, back, highlight, products = path.front(payload.normal)
        rgb = path.colour_phase(colour_depth(cfg), diffuse, spec, back, products)

        # the outputs, the flag, the tag and the valid bits
        out = {f"rgb{k}": v for k, v in enumerate(rgb)}
        out["highlight"] = stage.at(highlight, stage.step_of(rgb[0]), name="highlight")
        if cfg.tag_width:
            out["tag"] = stage.at(payload.tag, stage.step_of(rgb[0]), name="tag")
        out = stage.outputs(out)
        for k in range(3):
            m.d.comb += self.o.payload.rgb[k].eq(out[f"rgb{k}"])
        m.d.comb += self.o.payload.highlight.eq(out["highlight"])
        if cfg.tag_width:
            m.d.comb += self.o.payload.tag.eq(out["tag"])
        m.d.comb += self.o.valid.eq(stage.at(taken, stage.latency, name="valid", control=True))
        return stage

    def elaborate(self, platform):
        m = Module()
        self.build(m, platform)
        return m
