"""The engines that run a command stream on the module, and the
testbenches of its units: the Amaranth simulator (:mod:`.shader_sim` for
the module, :mod:`.harness` for a stream unit, :mod:`.axis_sim` for the
AXI4-Stream top) and Verilator (:mod:`.verilator_shader`,
:mod:`.verilator` for a unit, with :mod:`.cpp_driver`'s C++). What every
module run returns and how a hang is told is :mod:`.runs`; every Amaranth
testbench runs the one cycle loop of :mod:`.driver` and checks a stalled
output with :class:`.harness.HeldOutput`. :mod:`.select` puts the model
(:func:`hshade.model.shader.shade`) and the two simulators behind one
interface, chosen by name."""
