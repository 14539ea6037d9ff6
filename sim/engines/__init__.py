"""The engines that run a command stream on the module, and the
testbenches of its units: the Amaranth simulator (:mod:`.shader_sim` for
the module, :mod:`.harness` for a stream unit, :mod:`.axis_sim` for the
AXI4-Stream top) and Verilator (:mod:`.verilator_shader`,
:mod:`.verilator` for a unit, with :mod:`.cpp_driver`'s C++). What every
module run returns and how a hang is told is :mod:`.runs`. The model
engine is :func:`hshade.model.shader.shade`; :func:`hshade.sim.render.run_frame`
chooses among them by name."""
