"""One Amaranth simulation run for the board's testbenches: the design on
its clocks, one testbench, a waveform when ``HSHADE_VCD`` asks for it."""

from amaranth.sim import Simulator

from hshade.sim.engines.harness import maybe_vcd


def simulate(dut, bench, name, *, clocks=None):
    """Run ``bench`` (an async testbench) against ``dut`` on ``clocks``
    (domain -> period in seconds; default a 1 MHz ``sync``; ``{}`` for
    none); ``name`` names
    the waveform, ``$HSHADE_VCD/<name>.vcd``."""
    sim = Simulator(dut)
    for domain, period in ({"sync": 1e-6} if clocks is None else clocks).items():
        sim.add_clock(period, domain=domain)
    sim.add_testbench(bench)
    with maybe_vcd(sim, name, None):
        sim.run()
