"""A multiplication from register to register, and its DSP-block form.

``registered_product`` registers both operands and then their product, on
the stage's enable: the product is there two steps after the operands. In
the generic RTL these are three fabric registers around a ``*``, which is
what the simulators, the Verilog and the tests see.

For synthesis, ``sim/flow/synth.py`` elaborates with a :class:`DspTarget` as
Amaranth's ``platform``. Then a product whose operands fit an ECP5
``MULT18X18D`` becomes one such block with the same registers packed into
it: the operand registers as its input registers (``registers="all"`` or
``"input"``; ``"output"`` keeps them in the fabric) and the product register
as its output register (``"all"`` or ``"output"``; ``"input"`` keeps it in
the fabric), all clocked by ``sync`` and enabled by the stage's
``advance`` on ``CE0``. Yosys infers the block but never packs its
registers on ECP5, so the registers would sit in slices, where placement
puts them far from the block, and a path of routing alone from a slice to
its block sets the clock (docs/timing.md). The block's registers do not
reset (``RST0`` is 0); neither do the fabric ones (data registers, see
:class:`~hshade.hdl.pipeline.Stage`). Same integers either way: the block
computes ``P = A * B`` in 36 bits of operands sign- or zero-extended to 18,
and the product is its low bits, as many as the generic ``a * b`` has.
"""

from dataclasses import dataclass

from amaranth.hdl import ClockSignal, Instance, Signal, Value, signed, unsigned


__all__ = ["DspTarget", "DSP_WIDTH", "registered_product", "product_register", "fits_dsp"]

#: Operand width of a MULT18X18D.
DSP_WIDTH = 18

_REGISTERS = ("all", "input", "output")


@dataclass(frozen=True)
class DspTarget:
    """The ``platform`` of a synthesis elaboration that maps products to
    MULT18X18D blocks with packed registers.

    registers : ``"input"`` (the operand registers; the product register
        stays in the fabric), ``"all"`` (operand and product registers in
        the block) or ``"output"`` (the product register only).
    min_width : a product with an operand narrower than this stays generic
        (the flow builds such products from logic to save DSP blocks).
    """
    registers: str = "input"
    min_width: int = 0

    def __post_init__(self):
        if self.registers not in _REGISTERS:
            raise ValueError(f"registers must be one of {', '.join(_REGISTERS)}, "
                             f"not {self.registers!r}")
        if not isinstance(self.min_width, int) or not 0 <= self.min_width <= DSP_WIDTH:
            raise ValueError(f"min_width must be an integer from 0 to {DSP_WIDTH}, "
                             f"not {self.min_width!r}")


def _operand_signedness(a_shape, b_shape):
    """``(signed, ok)``: how both operands enter an 18 x 18 block, as signed
    (each sign- or zero-extended) or as unsigned, and whether they fit."""
    if not (a_shape.signed or b_shape.signed):
        return False, max(a_shape.width, b_shape.width) <= DSP_WIDTH
    def signed_width(s):
        return s.width if s.signed else s.width + 1
    return True, max(signed_width(a_shape), signed_width(b_shape)) <= DSP_WIDTH


def fits_dsp(a_shape, b_shape, target):
    """Whether ``registered_product`` maps operands of these shapes to a
    block on ``target`` (a :class:`DspTarget`, or anything else: never)."""
    if not isinstance(target, DspTarget):
        return False
    if min(a_shape.width, b_shape.width) < target.min_width:
        return False
    return _operand_signedness(a_shape, b_shape)[1]


def registered_product(stage, a, b, *, name, shape=None, platform=None):
    """``a * b`` two steps after ``a`` and ``b``: operand registers (of
    ``shape``, if given; one for a square, ``b is a``), then the product
    register; one MULT18X18D on a :class:`DspTarget` ``platform`` where
    the operands fit."""
    a_shape = shape if shape is not None else Value.cast(a).shape()
    b_shape = shape if shape is not None else Value.cast(b).shape()
    if not fits_dsp(a_shape, b_shape, platform):
        a, b = _operand_registers(stage, a, b, name=name, shape=shape)
        return stage.reg(a * b, name=f"{name}_prod")
    if platform.registers == "output":
        a, b = _operand_registers(stage, a, b, name=name, shape=shape)
    product = _mult18x18d(stage, a, b, a_shape, b_shape, name=name,
                          input_registers=platform.registers != "output",
                          output_register=platform.registers != "input")
    if platform.registers == "input":
        product = stage.reg(product, name=f"{name}_prod_q")
    return product


def product_register(stage, a, b, *, name, platform=None):
    """``a * b`` one step after ``a`` and ``b``, in a register; on a
    :class:`DspTarget` ``platform`` where the operands fit, a MULT18X18D
    with that register as its output register (whatever ``registers``
    says: the operands' registers belong to the caller, only the product's
    can move into the block). Yosys would infer the same block bare, its
    register in a slice: the product's delay and the routes to and from a
    block far from its logic would then be one path (docs/timing.md)."""
    a, b = Value.cast(a), Value.cast(b)
    if not fits_dsp(a.shape(), b.shape(), platform):
        return stage.reg(a * b, name=name)
    return _mult18x18d(stage, a, b, a.shape(), b.shape(), name=name,
                       input_registers=False, output_register=True)


def _operand_registers(stage, a, b, *, name, shape):
    """The operand registers; a square's one register."""
    ra = stage.reg(a, name=f"{name}_a", shape=shape)
    return ra, (ra if b is a else stage.reg(b, name=f"{name}_b", shape=shape))


def _mult18x18d(stage, a, b, a_shape, b_shape, *, name, input_registers, output_register):
    """The block; its product is ``input_registers + output_register``
    steps after ``a`` and ``b``."""
    is_signed, _ = _operand_signedness(a_shape, b_shape)
    wide = signed(DSP_WIDTH) if is_signed else unsigned(DSP_WIDTH)
    name = stage.full_name(name)
    a18, b18 = Signal(wide, name=f"{name}_dsp_a"), Signal(wide, name=f"{name}_dsp_b")
    # the operands in their own shapes first, then extended as those shapes say
    a_in, b_in = Signal(a_shape, name=f"{name}_a_in"), Signal(b_shape, name=f"{name}_b_in")
    p = Signal(2 * DSP_WIDTH, name=f"{name}_dsp_p")
    stage.m.d.comb += [a_in.eq(a), b_in.eq(b), a18.eq(a_in), b18.eq(b_in)]
    reg = "CLK0" if input_registers else "NONE"
    out_reg = "CLK0" if output_register else "NONE"
    stage.m.submodules[f"{name}_dsp"] = Instance(
        "MULT18X18D",
        p_REG_INPUTA_CLK=reg, p_REG_INPUTA_CE="CE0", p_REG_INPUTA_RST="RST0",
        p_REG_INPUTB_CLK=reg, p_REG_INPUTB_CE="CE0", p_REG_INPUTB_RST="RST0",
        p_REG_OUTPUT_CLK=out_reg, p_REG_OUTPUT_CE="CE0", p_REG_OUTPUT_RST="RST0",
        p_GSR="DISABLED", p_RESETMODE="SYNC",
        **{f"i_A{k}": a18[k] for k in range(DSP_WIDTH)},
        **{f"i_B{k}": b18[k] for k in range(DSP_WIDTH)},
        **{f"i_C{k}": 0 for k in range(DSP_WIDTH)},
        i_SIGNEDA=int(is_signed), i_SIGNEDB=int(is_signed), i_SOURCEA=0, i_SOURCEB=0,
        i_CLK0=ClockSignal("sync"), i_CE0=stage.advance, i_RST0=0,
        **{f"o_P{k}": p[k] for k in range(2 * DSP_WIDTH)})
    # the shape the generic ``a * b`` has
    product = Signal((Signal(a_shape) * Signal(b_shape)).shape(), name=f"{name}_prod")
    stage.m.d.comb += product.eq(p[:len(product)])
    return stage.made(product, a, b, steps=int(input_registers) + int(output_register),
                      kind="product")
