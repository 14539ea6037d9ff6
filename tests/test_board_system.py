"""The board system's own blocks in the Amaranth simulator (the frame
writer's colour and its edge, the swap across the clock domains, the
command player's wait for a drawn frame, the ROM feeder), the screen
reader's colour exhaustively, and the ULX3S build's checks and pins.
The whole system through Verilator is in test_board_screen.py."""

import numpy as np
import pytest
from amaranth.hdl import Module, Signal
from amaranth.lib.memory import Memory

from hshade.formats.board import (CORE_HZ, FB_HEIGHT, FB_WIDTH, PIXEL_HZ, TMDS_BIT_HZ,
                                  packet_bytes, PacketType, rgb565, rgb565_to_888)
from hshade.hdl.board.framebuffer import FB_PIXEL, BankSwap, FrameWriter, bank_address, rgb888_of
from hshade.hdl.board.player import SETTLE_CYCLES, CommandPlayer, RomFeeder
from hshade.hdl.board.ulx3s import PLL, pll_parameters
from hshade.hdl.board.system import BoardSystem
from hshade.hdl.board.ulx3s import Ulx3sTop
from hshade.sim.board.build import (NAME, BoardFitError, check_board, frame_buffer_blocks,
                                    platform_files)
from board_bench import simulate
from unbuilt import unbuilt


#: The board's two clocks, for a block that runs in both.
BOTH_DOMAINS = {"sync": 1 / CORE_HZ, "pixel": 1 / PIXEL_HZ}


# -- the frame writer ----------------------------------------------------------

class _WriterTop:
    """A FrameWriter on a small memory (two banks' worth is not needed: the
    address is checked, the word read back from the memory)."""

    def __init__(self):
        self.memory = Memory(shape=FB_PIXEL, depth=2 * FB_WIDTH * FB_HEIGHT, init=[])
        self.writer = FrameWriter(self.memory.write_port())

    def module(self):
        m = Module()
        m.submodules.memory = self.memory
        m.submodules.writer = self.writer
        return m


def test_writer_packs_rgb565_and_drops_what_is_outside():
    top = _WriterTop()
    rng = np.random.default_rng(1)
    pixels = [(int(x), int(y), tuple(int(c) for c in rng.integers(0, 256, 3)), int(bank))
              for x, y, bank in zip(rng.integers(0, FB_WIDTH, 40), rng.integers(0, FB_HEIGHT, 40),
                                    rng.integers(0, 2, 40))]
    # an edge tile's pixels beyond the frame, which must not land anywhere
    outside = [(FB_WIDTH, 3, (255, 255, 255), 0), (5, FB_HEIGHT, (255, 255, 255), 0),
               (FB_WIDTH + 63, FB_HEIGHT + 15, (255, 255, 255), 1)]
    writer = top.writer

    async def bench(ctx):
        for x, y, rgb, bank in outside + pixels:
            ctx.set(writer.i.valid, 1)
            ctx.set(writer.i.payload, {"x": x, "y": y, "rgb": list(rgb)})
            ctx.set(writer.bank, bank)
            await ctx.tick()
        ctx.set(writer.i.valid, 0)
        await ctx.tick().repeat(2)
        data = top.memory.data
        for x, y, rgb, bank in pixels:
            assert ctx.get(data[bank_address(bank, x, y)].as_value()) == int(rgb565([rgb])[0]), \
                (x, y, rgb, bank)
        written = {bank_address(bank, x, y) for x, y, _, bank in pixels}
        # where an outside pixel would land, were its coordinates wrapped or
        # its row overflowed into the next
        for x, y, _, bank in outside:
            for address in (bank_address(bank, x % 512, y % 256), bank_address(bank, 0, y + 1)):
                if address not in written and address < top.memory.depth:
                    assert ctx.get(data[address].as_value()) == 0, (x, y)

    simulate(top.module(), bench, "board_writer")


# -- the screen reader's colour, every word ------------------------------------

def test_reader_expands_every_rgb565_word():
    word = Signal(FB_PIXEL)
    rgb = [Signal(8, name=f"c{i}") for i in range(3)]
    m = Module()
    m.d.comb += [c.eq(v) for c, v in zip(rgb, rgb888_of(word))]
    words = np.arange(1 << 16)
    expected = rgb565_to_888(words)

    async def bench(ctx):
        for value in words:
            ctx.set(word.as_value(), int(value))
            assert [ctx.get(c) for c in rgb] == list(expected[value]), hex(value)

    simulate(m, bench, "board_rgb565", clocks={})


# -- the swap across the clock domains -----------------------------------------

def test_swap_waits_for_the_blank_and_changes_both_banks():
    swap = BankSwap()
    events = []

    async def bench(ctx):
        assert (ctx.get(swap.draw_bank), ctx.get(swap.show_bank)) == (1, 0)
        for frame in range(3):
            ctx.set(swap.request, 1)
            await ctx.tick()
            ctx.set(swap.request, 0)
            for _ in range(200):
                assert ctx.get(swap.pending) == 1
                await ctx.tick()
            # the pixel side's blank: one pixel cycle
            ctx.set(swap.vblank, 1)
            await ctx.tick("pixel")
            ctx.set(swap.vblank, 0)
            cycles = 0
            while ctx.get(swap.pending):
                assert not ctx.get(swap.done)
                await ctx.tick()
                cycles += 1
            assert ctx.get(swap.done) == 1
            await ctx.tick()
            events.append(cycles)
            assert ctx.get(swap.draw_bank) != ctx.get(swap.show_bank)
            assert ctx.get(swap.show_bank) == (frame + 1) % 2
            # a blank with nothing asked changes nothing
            ctx.set(swap.vblank, 1)
            await ctx.tick("pixel")
            ctx.set(swap.vblank, 0)
            await ctx.tick().repeat(8)
            assert ctx.get(swap.show_bank) == (frame + 1) % 2 and not ctx.get(swap.pending)

    simulate(swap, bench, "board_swap", clocks=BOTH_DOMAINS)
    # two synchronizer stages and the edge: a few core cycles, never hundreds
    assert all(c <= 8 for c in events), events


# -- the command player ----------------------------------------------------------

def _entry(word=0, last=0, show=0):
    return {"word": word, "last": last, "show": show}


def test_player_holds_the_words_behind_a_show_until_the_swap():
    player = CommandPlayer()
    entries = [_entry(1), _entry(2, 1), _entry(show=1), _entry(3, 1)]
    out = []

    async def bench(ctx):
        ctx.set(player.cmd.ready, 1)
        ctx.set(player.idle, 0)
        k, cycle, swapped_at, busy_until = 0, 0, None, 30
        while k < len(entries) and cycle < 500:
            ctx.set(player.i.valid, 1)
            ctx.set(player.i.payload, entries[k])
            ctx.set(player.idle, cycle >= busy_until)
            ctx.set(player.swap_pending, swapped_at is not None and cycle < swapped_at + 50)
            if ctx.get(player.swap):
                assert swapped_at is None and cycle >= busy_until + SETTLE_CYCLES - 1
                swapped_at = cycle
            if ctx.get(player.cmd.valid):
                out.append((cycle, ctx.get(player.cmd.payload.data), ctx.get(player.cmd.payload.last)))
            if ctx.get(player.i.ready):
                k += 1
            await ctx.tick()
            cycle += 1
        assert k == len(entries)
        assert [(d, l) for _, d, l in out] == [(1, 0), (2, 1), (3, 1)]
        # the word behind the SHOW went only after the swap was done
        assert out[-1][0] >= swapped_at + 50

    simulate(player, bench, "board_player")


# -- the ROM feeder --------------------------------------------------------------

def test_rom_feeder_plays_its_bytes_only_while_there_is_room():
    rom = packet_bytes(PacketType.COMMANDS, range(20)) + packet_bytes(PacketType.SHOW)
    feeder = RomFeeder(rom=rom)
    got = []

    async def bench(ctx):
        for cycle in range(3 * len(rom) + 10):
            room = (cycle // 7) % 2 == 0
            ctx.set(feeder.room, room)
            if ctx.get(feeder.o.valid):
                got.append(ctx.get(feeder.o.payload.data))
            await ctx.tick()
        assert not ctx.get(feeder.active)

    simulate(feeder, bench, "board_rom")
    assert bytes(got) == rom


def test_rom_feeder_refuses_an_empty_rom():
    with unbuilt(), pytest.raises(TypeError, match="rom must be non-empty bytes"):
        RomFeeder(rom=b"")


# -- the ULX3S build -------------------------------------------------------------

def test_pll_makes_each_domains_clock():
    params = pll_parameters()
    vco = PLL["vco_hz"]
    assert 25_000_000 * params["p_CLKFB_DIV"] * params["p_CLKOP_DIV"] == vco
    assert vco // params["p_CLKOP_DIV"] == TMDS_BIT_HZ // 2
    assert vco // params["p_CLKOS_DIV"] == PIXEL_HZ
    assert vco // params["p_CLKOS2_DIV"] == CORE_HZ


@pytest.mark.parametrize("board", ["ulx3s-12f", "ulx3s-25f", "ulx3s-45f"])
def test_a_board_without_room_for_the_frame_buffer_is_refused(board):
    with pytest.raises(BoardFitError, match=rf"^--board {board}: its \d+ block RAMs cannot hold"):
        check_board(board)


def test_an_unknown_board_is_refused():
    with pytest.raises(BoardFitError, match="--board must be one of"):
        check_board("ulx3s-100f")


def test_frame_buffer_blocks():
    # two banks of 76,800 16-bit words in 1024 x 18 blocks
    assert frame_buffer_blocks() == 150
    assert check_board("ulx3s-85f").device == "LFE5U-85F"


def test_the_pins_and_clocks_of_the_ulx3s():
    files = platform_files(check_board("ulx3s-85f")(), Ulx3sTop(system=BoardSystem()))
    lpf = files[f"{NAME}.lpf"]
    # the oscillator, the FTDI UART (the FPGA receives on M1), the GPDI pairs
    for port, site in (("clk25_0__io", "G2"), ("uart_0__rx__io", "M1"), ("uart_0__tx__io", "L4"),
                       ("hdmi_0__d__p[0]", "A16"), ("hdmi_0__d__p[1]", "A14"),
                       ("hdmi_0__d__p[2]", "A12"), ("hdmi_0__clk__p", "A17")):
        assert f'LOCATE COMP "{port}" SITE "{site}";' in lpf
    for net, hz in (("pll_sync", CORE_HZ), ("pll_pixel", PIXEL_HZ), ("pll_tmds", TMDS_BIT_HZ // 2)):
        assert f'FREQUENCY NET "{net}" {float(hz)} HZ;' in lpf
    assert "EHXPLLL" in files[f"{NAME}.il"] and "booth" in files[f"{NAME}.ys"]


@pytest.mark.parametrize("params, message", [
    ({"divisor": 3}, "divisor must be an integer of at least 4"),
    ({"rom": b""}, "rom must be non-empty bytes or None"),
    ({"rom": "sphere"}, "rom must be non-empty bytes or None"),
    ({"timing": (640, 480)}, "VideoTiming"),
])
def test_a_bad_board_parameter_is_refused(params, message):
    with unbuilt(), pytest.raises((TypeError, ValueError), match=message):
        BoardSystem(**params)
