"""The synthesis form of the registered multiplications (hdl/dsp.py): which
products become MULT18X18D blocks, with which registers, and that the light
unit so built computes the model's integers when the block does what the
ECP5 sysDSP documentation says (a behavioural model of the block, below,
under Verilator, with random gaps and stalls)."""

import numpy as np
import pytest
from amaranth.hdl import signed, unsigned

from hshade.hdl.dsp import DspTarget, fits_dsp
from hshade.hdl.light import CONFIG_LAYOUT, LightUnit
from hshade.model.light import corner_normals, normal_set, setup_normals, setup_set
from hshade.sim.engines.harness import CosimMismatch, compare, pack
from hshade.sim.engines.verilator import run_verilated

from test_light import light_case


def test_target_validation():
    with pytest.raises(ValueError, match="registers must be one of all, input, output, not 'none'"):
        DspTarget(registers="none")
    with pytest.raises(ValueError, match="min_width must be an integer from 0 to 18, not 19"):
        DspTarget(min_width=19)


@pytest.mark.parametrize("a,b,fits", [
    (signed(17), signed(17), True),           # the shared multiplier's operands
    (signed(16), signed(16), True),           # a square of a NORMAL component
    (signed(18), signed(18), True),
    (signed(16), unsigned(17), True),         # unsigned 17 extends to signed 18
    (signed(16), unsigned(18), False),        # unsigned 18 with a signed one: 19 bits
    (unsigned(18), unsigned(18), True),
    (signed(19), signed(8), False),
    (unsigned(24), unsigned(16), False),
])
def test_which_products_fit(a, b, fits):
    assert fits_dsp(a, b, DspTarget()) == fits
    assert not fits_dsp(a, b, None)


def test_narrow_products_stay_generic():
    target = DspTarget(min_width=12)
    assert not fits_dsp(unsigned(11), signed(17), target)
    assert fits_dsp(unsigned(12), signed(17), target)


def _verilog(unit, target):
    from amaranth.back import verilog
    return verilog.convert(unit, name="light", platform=target, emit_src=False)


@pytest.mark.parametrize("per_cycle,normalize,blocks,log_blocks", [
    (False, False, 6, 0), (False, True, 8, 2), (True, False, 12, 0), (True, True, 15, 3)])
def test_light_unit_blocks(per_cycle, normalize, blocks, log_blocks):
    """Six shared multipliers or twelve, and the normalized build's two or
    three squarers, with the registers ``registers`` says; the normalized
    build's log2 interpolations (one per log2) with their product register
    in the block whatever it says (``product_register``); in the generic
    Verilog, none."""
    params = dict(per_cycle=per_cycle, normalize=normalize)
    assert "MULT18X18D" not in _verilog(LightUnit(**params), None)
    for registers, input_clk, output_clk in (("all", "CLK0", "CLK0"), ("input", "CLK0", "NONE"),
                                             ("output", "NONE", "CLK0")):
        text = _verilog(LightUnit(**params), DspTarget(registers=registers))
        assert text.count("MULT18X18D #(") == blocks + log_blocks
        inputs = blocks + (log_blocks if input_clk == "NONE" else 0)
        assert text.count(f'.REG_INPUTA_CLK("{input_clk}")') == inputs
        assert text.count(f'.REG_INPUTB_CLK("{input_clk}")') == inputs
        outputs = blocks + (log_blocks if output_clk == "CLK0" else 0)
        assert text.count(f'.REG_OUTPUT_CLK("{output_clk}")') == outputs


def _block_model(*, signed_operands=True):
    """The MULT18X18D as far as hdl/dsp.py uses it: 18 x 18 bits, each
    operand signed or not, optional input and output registers on CLK0
    with CE0 and a synchronous RST0. ``signed_operands=False`` breaks it:
    the block ignores SIGNEDA and SIGNEDB."""
    sign_a, sign_b = ("SIGNEDA", "SIGNEDB") if signed_operands else ("1'b0", "1'b0")
    bits = lambda p, n: ", ".join(f"{p}{k}" for k in reversed(range(n)))
    ports = ([f"A{k}" for k in range(18)] + [f"B{k}" for k in range(18)]
             + [f"C{k}" for k in range(18)]
             + ["SIGNEDA", "SIGNEDB", "SOURCEA", "SOURCEB", "CLK0", "CE0", "RST0"])
    params = [f"REG_{r}_{s}" for r in ("INPUTA", "INPUTB", "OUTPUT") for s in ("CLK", "CE", "RST")]
    return f"""
module MULT18X18D #(
  {", ".join(f'parameter {p} = "NONE"' for p in params)},
  parameter GSR = "ENABLED", parameter RESETMODE = "SYNC"
) (
  {", ".join(f"input {p}" for p in ports)},
  {", ".join(f"output P{k}" for k in range(36))}
);
  wire [17:0] a_in = {{{bits("A", 18)}}};
  wire [17:0] b_in = {{{bits("B", 18)}}};
  reg [17:0] a_reg, b_reg;
  reg [35:0] p_reg;
  wire [17:0] a = REG_INPUTA_CLK == "NONE" ? a_in : a_reg;
  wire [17:0] b = REG_INPUTB_CLK == "NONE" ? b_in : b_reg;
  wire [35:0] a_ext = {{{{18{{{sign_a} & a[17]}}}}, a}};
  wire [35:0] b_ext = {{{{18{{{sign_b} & b[17]}}}}, b}};
  wire [35:0] product = a_ext * b_ext;
  always @(posedge CLK0) begin
    if (RST0) begin
      a_reg <= 18'd0; b_reg <= 18'd0; p_reg <= 36'd0;
    end else if (CE0) begin
      a_reg <= a_in; b_reg <= b_in; p_reg <= product;
    end
  end
  wire [35:0] p = REG_OUTPUT_CLK == "NONE" ? product : p_reg;
  assign {{{bits("P", 36)}}} = p;
endmodule
"""


# every register placement on the shared builds; the per-cycle builds (whose
# colour products are unsigned x unsigned) with all of them in the block
BLOCK_BUILDS = [pytest.param(False, nz, r, id=f"shared-{'normalize' if nz else 'plain'}-{r}")
                for nz in (False, True) for r in ("all", "input", "output")]
BLOCK_BUILDS += [pytest.param(True, nz, "all", id=f"per_cycle-{'normalize' if nz else 'plain'}-all")
                 for nz in (False, True)]


@pytest.mark.parametrize("per_cycle,normalize,registers", BLOCK_BUILDS)
def test_light_unit_with_blocks_matches_model(per_cycle, normalize, registers):
    """A slice of the test normals and every corner case under two
    configurations, through the light unit built with MULT18X18D blocks:
    the model's outputs, and the generic unit's latency."""
    setups = setup_set()
    for k, setup in enumerate(setups[:2]):
        normals = np.concatenate([normal_set()[k::16], setup_normals(corner_normals(), setup)])
        dut, inputs, expected, _ = light_case(normals, setup, seed=k, per_cycle=per_cycle,
                                              normalize=normalize, tag_width=12)
        text = _verilog(dut, DspTarget(registers=registers, min_width=12)) + _block_model()
        shapes = dict(in_shape=dut.i.payload.shape(), out_shape=dut.o.payload.shape())
        constants = {"setup": pack(CONFIG_LAYOUT, setup.port_value())}
        run = run_verilated(text, top="light", items=inputs, gap=0.25, stall=0.25, seed=k,
                            constants=constants, **shapes)
        compare(f"light with blocks ({registers})", inputs, expected, run)
        run = run_verilated(text, top="light", items=inputs[:200], constants=constants,
                            **shapes)
        compare(f"light with blocks ({registers}), full rate", inputs, expected[:200], run)
        assert set(run.latencies) == {dut.latency}


def test_a_wrong_block_is_caught():
    """The comparison above can fail: a block that multiplies its operands
    as unsigned gives the light unit the wrong products."""
    setup = setup_set()[0]
    normals = setup_normals(corner_normals(), setup)
    dut, inputs, expected, _ = light_case(normals, setup, tag_width=12)
    text = _verilog(dut, DspTarget(min_width=12)) + _block_model(signed_operands=False)
    shapes = dict(in_shape=dut.i.payload.shape(), out_shape=dut.o.payload.shape())
    run = run_verilated(text, top="light", items=inputs,
                        constants={"setup": pack(CONFIG_LAYOUT, setup.port_value())}, **shapes)
    with pytest.raises(CosimMismatch):
        compare("light with a wrong block", inputs, expected, run)


def test_shading_module_with_blocks_matches_the_generic_one():
    """The whole module as ``hshade synth`` elaborates it (every product that
    fits a block a MULT18X18D: the light units' with their operand
    registers in the block, the set-up's, the divider's and the log2
    interpolations' with their product register in it), under Verilator
    with the block model and random stalls: the model's fragments, buffers
    and counters, on the same cycles as the generic Verilog."""
    from amaranth.back import verilog
    from hshade.hdl.shader import ShadingModule
    from hshade.model.shader import OP_READ_OUT, shade
    from hshade.formats import ShaderConfig
    from hshade.sim.render import prepare
    from hshade.sim.engines.verilator_shader import TOP, run_verilated_shader

    size = 32
    _, _, commands = prepare("sphere", "htest", size=size)
    commands = commands + [{"op": OP_READ_OUT, "body": {}}]
    model = shade(commands, ShaderConfig(width=size, height=size))
    target = DspTarget(registers="input", min_width=12)
    text = verilog.convert(ShadingModule(width=size, height=size), name=TOP, platform=target,
                           emit_src=False)
    assert text.count(".REG_OUTPUT_CLK(\"CLK0\")") >= 10     # the product registers moved in
    blocks = run_verilated_shader(commands, width=size, height=size, stall=0.2, seed=3,
                                  verilog_text=text + _block_model())
    for k, (want, got) in enumerate(zip(model.fragments, blocks.fragments)):
        if want != got:
            raise CosimMismatch(f"with blocks: fragment {k} (polygon {want['poly']}, cycle "
                                f"{blocks.frag_cycles[k]}): RTL {got}, model {want}")
    assert len(blocks.fragments) == len(model.fragments) > 500
    assert blocks.frames == [w for frame in model.frames for w in frame]
    assert blocks.status["phong_polygons"] == model.phong_polygons > 0
    generic = run_verilated_shader(commands, width=size, height=size, stall=0.2, seed=3)
    for field in ("frag_cycles", "cmd_cycles", "cycles", "status"):
        assert getattr(blocks, field) == getattr(generic, field), field
