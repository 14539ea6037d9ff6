"""The ULX3S top: the board system on its pins, with the PLL and the DVI
serializer.

Pins (amaranth-boards' ULX3S resources): the 25 MHz oscillator, the FTDI
UART (``uart`` 0: the FPGA receives on M1, sends on L4), the GPDI
connector's three TMDS pairs and clock pair (``hdmi`` 0), the eight LEDs,
and the ESP32's GPIO0 held high (the ESP32 resets the FPGA's configuration
if it pulls that line low while it boots).

Clocks: one EHXPLLL makes the core's 50 MHz (``sync``), the pixels' 25 MHz
(``pixel``) and the TMDS shift clock's 125 MHz (``tmds``, two bits a cycle
on DDR outputs) from one 750 MHz VCO, so the three are related and their
edges aligned. Each domain leaves reset through its own
``ResetSynchronizer`` once the PLL is locked.
"""

from amaranth.hdl import ClockDomain, ClockSignal, Elaboratable, Instance, Module, Signal
from amaranth.lib import io
from amaranth.lib.cdc import ResetSynchronizer

from ...formats.board import CORE_HZ, PIXEL_HZ, TMDS_BIT_HZ
from .video import TmdsSerializer


__all__ = ["OSCILLATOR_HZ", "PLL", "pll_parameters", "Ulx3sTop"]

#: The ULX3S's oscillator.
OSCILLATOR_HZ = 25_000_000

#: The PLL: VCO and the dividers of its outputs (CLKOP feeds back).
PLL = {"vco_hz": 750_000_000, "tmds": ("CLKOP", 6), "pixel": ("CLKOS", 30),
       "sync": ("CLKOS2", 15)}

_DOMAIN_HZ = {"sync": CORE_HZ, "pixel": PIXEL_HZ, "tmds": TMDS_BIT_HZ // 2}


def pll_parameters():
    """The EHXPLLL's parameters, each output's divider checked against the
    frequency its domain needs."""
    vco = PLL["vco_hz"]
    if not 400_000_000 <= vco <= 800_000_000:
        raise ValueError(f"the ECP5 PLL's VCO runs at 400 to 800 MHz, not {vco / 1e6} MHz")
    params = {"p_CLKI_DIV": 1, "p_FEEDBK_PATH": "CLKOP",
              # CLKOP / CLKI: the feedback divider sets the VCO through CLKOP's
              "p_CLKFB_DIV": vco // PLL["tmds"][1] // OSCILLATOR_HZ,
              "p_PLLRST_ENA": "DISABLED", "p_INTFB_WAKE": "DISABLED",
              "p_STDBY_ENABLE": "DISABLED", "p_DPHASE_SOURCE": "DISABLED",
              "p_OUTDIVIDER_MUXA": "DIVA", "p_OUTDIVIDER_MUXB": "DIVB",
              "p_OUTDIVIDER_MUXC": "DIVC", "p_OUTDIVIDER_MUXD": "DIVD"}
    for domain, (output, divider) in ((d, PLL[d]) for d in ("tmds", "pixel", "sync")):
        if vco // divider != _DOMAIN_HZ[domain] or vco % divider:
            raise ValueError(f"{output} divides {vco} Hz by {divider}: not the "
                             f"{_DOMAIN_HZ[domain]} Hz of the {domain} domain")
        params.update({f"p_{output}_ENABLE": "ENABLED", f"p_{output}_DIV": divider,
                       # the phase counters as the vendor's tool sets them
                       # for 0 degrees: half of the feedback output's divider
                       f"p_{output}_CPHASE": PLL["tmds"][1] // 2, f"p_{output}_FPHASE": 0})
    return params


class Ulx3sTop(Elaboratable):
    """A :class:`~hshade.hdl.board.system.BoardSystem` on the ULX3S."""

    def __init__(self, *, system):
        self.system = system

    def elaborate(self, platform):
        m = Module()
        self._clocks(m, platform)
        m.submodules.system = system = self.system
        uart = platform.request("uart", 0, dir="-")
        m.submodules.uart_rx = rx = io.Buffer("i", uart.rx)
        m.submodules.uart_tx = tx = io.Buffer("o", uart.tx)
        m.d.comb += [system.uart_rx.eq(rx.i), tx.o.eq(system.uart_tx)]
        hdmi = platform.request("hdmi", 0, dir="-")
        m.submodules.dvi = dvi = TmdsSerializer(data_port=hdmi.d, clock_port=hdmi.clk)
        m.d.comb += dvi.symbols.eq(system.tmds)
        for k in range(8):
            led = platform.request("led", k, dir="-")
            m.submodules[f"led{k}"] = buf = io.Buffer("o", led)
            m.d.comb += buf.o.eq(system.leds[k])
        esp32 = platform.request("esp32", 0, dir="-")
        m.submodules.esp32_gpio0 = gpio0 = io.Buffer("o", esp32.gpio0)
        m.d.comb += gpio0.o.eq(1)
        return m

    def _clocks(self, m, platform):
        clk25 = platform.request("clk25", 0, dir="-")
        m.submodules.clk25 = clk_in = io.Buffer("i", clk25)
        outputs = {d: Signal(name=f"pll_{d}") for d in ("sync", "pixel", "tmds")}
        locked = Signal(name="pll_locked")
        m.submodules.pll = Instance(
            "EHXPLLL", **pll_parameters(),
            i_CLKI=clk_in.i, i_CLKFB=outputs["tmds"], i_RST=0, i_STDBY=0,
            i_PHASESEL0=0, i_PHASESEL1=0, i_PHASEDIR=1, i_PHASESTEP=1, i_PHASELOADREG=1,
            i_PLLWAKESYNC=0, i_ENCLKOP=0,
            **{f"o_{PLL[d][0]}": outputs[d] for d in outputs}, o_LOCK=locked)
        for domain, clock in outputs.items():
            m.domains += ClockDomain(domain)
            m.d.comb += ClockSignal(domain).eq(clock)
            m.submodules[f"reset_{domain}"] = ResetSynchronizer(~locked, domain=domain)
            platform.add_clock_constraint(clock, _DOMAIN_HZ[domain])
