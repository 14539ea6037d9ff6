"""``hshade board sim``: the whole board system through Verilator, from the
bytes on the serial line to the picture on the monitor.

The board system's Verilog (:class:`~hshade.hdl.board.system.BoardSystem`,
everything but the PLL and the DDR serializer) runs under a C++ driver
written here: the core clock and the pixel clock in their ratio (50 and
25 MHz: two core cycles a pixel, edges aligned, as from one PLL), the
host's bytes put on ``uart_rx`` bit by bit at the serial rate (8N1,
:data:`~hshade.formats.board.UART_DIVISOR` core cycles a bit), and the
TMDS symbols of the three channels taken every pixel clock, as they would
enter the serializer. The symbols are decoded by
:mod:`hshade.sim.board.tmds`, which knows nothing of the encoder, into
the timing and the picture a DVI monitor would show; ``uart_tx`` is
decoded from its level changes into the board's reply bytes.
"""

import bisect
import os
import pathlib
import subprocess
import tempfile
from dataclasses import dataclass

import numpy as np

from ...formats.board import (CORE_HZ, FB_HEIGHT, FB_WIDTH, PIXEL_HZ, UART_DIVISOR, VGA_640X480,
                              rgb565, rgb565_to_888)
from ...formats import ShaderConfig
from ...hdl.board.system import BoardSystem
from ...model.shader import shade
from ...model.tiles import TileGrid, assemble
from ..engines.harness import CosimMismatch
from ..engines.cpp_driver import CPP_PRELUDE
from ..engines.verilator import compile_cached, ports
from ..flow.verilog import to_verilog
from .link import board_frame_commands, frame_stream, status_request
from .tmds import decode_screen


__all__ = ["CORE_PER_PIXEL", "BoardRun", "board_verilog", "simulate_board", "uart_bytes",
           "expected_screen", "doubled", "model_frame", "ScreenCheck", "check_screen",
           "simulate_scene"]

#: Core clock cycles per pixel clock.
CORE_PER_PIXEL = CORE_HZ // PIXEL_HZ
assert CORE_PER_PIXEL * PIXEL_HZ == CORE_HZ

#: Pixel clocks captured after the last swap: from the first blank line
#: (where the swap happens) to the end of the next whole frame, and some.
_CAPTURE = VGA_640X480.h_total * (2 * VGA_640X480.v_total - VGA_640X480.v_active + 8)

_DRIVER = r"""
// argv: bytes-file tail-file frames capture-pixels max-cycles divisor symbols-out tx-out
static std::vector<uint8_t> load(const char* path) {
  std::vector<uint8_t> out; FILE* f = std::fopen(path, "rb");
  if (!f) return out;
  int c; while ((c = std::fgetc(f)) != EOF) out.push_back((uint8_t)c);
  std::fclose(f); return out;
}
// the line level of byte stream `bytes` sent back to back from `start`
static int level(const std::vector<uint8_t>& bytes, long long start, long long cycle, int div) {
  if (cycle < start) return 1;
  long long bit = (cycle - start) / div, k = bit / 10, b = bit % 10;
  if (k >= (long long)bytes.size()) return 1;
  if (b == 0) return 0;
  if (b == 9) return 1;
  return (bytes[k] >> (b - 1)) & 1;
}
static void tick(Vtop* top, bool pixel) {
  top->clk = 1; if (pixel) top->pixel_clk = 1; top->eval();
  top->clk = 0; top->pixel_clk = 0; top->eval();
}
int main(int argc, char** argv) {
  Verilated::commandArgs(1, argv);
  if (argc < 9) { std::fprintf(stderr, "usage\n"); return 2; }
  std::vector<uint8_t> bytes = load(argv[1]), tail = load(argv[2]);
  uint32_t frames = std::atoi(argv[3]);
  long long capture = std::atoll(argv[4]), max_cycles = std::atoll(argv[5]);
  int div = std::atoi(argv[6]);
  FILE* sym = std::fopen(argv[7], "wb"); FILE* tx = std::fopen(argv[8], "w");
  Vtop* top = new Vtop;
  top->uart_rx = 1; top->rst = 1; top->pixel_rst = 1; top->clk = 0; top->pixel_clk = 0;
  top->eval();
  for (int k = 0; k < 4 * CORE_PER_PIXEL; k++) tick(top, k % CORE_PER_PIXEL == 0);
  top->rst = 0; top->pixel_rst = 0; top->eval();
  long long cycle = 0, start = 16, tail_start = -1, captured = 0, shown_at = -1;
  long long bytes_end = start + (long long)bytes.size() * 10 * div;
  int last_tx = 1;
  while (cycle < max_cycles) {
    bool pixel = cycle % CORE_PER_PIXEL == 0;
    top->uart_rx = tail_start < 0 ? level(bytes, start, cycle, div)
                                  : level(tail, tail_start, cycle, div);
    top->eval();
    if ((int)top->uart_tx != last_tx) { std::fprintf(tx, "%lld %d\n", cycle, (int)top->uart_tx);
                                        last_tx = top->uart_tx; }
    if (shown_at < 0 && cycle >= bytes_end && top->frames >= frames) shown_at = cycle;
    if (shown_at >= 0 && pixel && captured < capture) {
      uint32_t s = top->tmds; std::fwrite(&s, 4, 1, sym); captured++;
      if (captured == capture) tail_start = cycle + 1;
    }
    if (tail_start >= 0 && cycle > tail_start + ((long long)tail.size() * 10 + 40 * 10 * 8) * div)
      break;
    tick(top, pixel);
    cycle++;
  }
  std::fclose(sym); std::fclose(tx);
  std::printf("C %lld %lld %u\n", cycle, shown_at, (unsigned)top->frames);
  top->final(); delete top;
  return shown_at < 0 || captured < capture ? 1 : 0;
}
"""


def board_verilog(*, cfg=None, rom=None):
    """The board system's Verilog, module ``board``."""
    return to_verilog(BoardSystem(cfg=cfg, rom=rom), name="board")


def _harness():
    return CPP_PRELUDE + f"static const int CORE_PER_PIXEL = {CORE_PER_PIXEL};\n" + _DRIVER


@dataclass
class BoardRun:
    """What a simulated board did: the TMDS symbols captured (pixel clocks,
    3: blue, green, red), the bytes it sent back, the core cycles run, the
    cycle its last frame was shown, and the frames it counted."""
    symbols: np.ndarray
    reply: bytes
    cycles: int
    shown_at: int
    frames: int

    def screen(self):
        """The decoded screen (:func:`hshade.sim.board.tmds.decode_screen`)."""
        return decode_screen(self.symbols[:, 0], self.symbols[:, 1], self.symbols[:, 2])


def simulate_board(line, *, frames=1, tail=b"", cfg=None, rom=None, max_cycles=None):
    """Run the board system on the bytes ``line`` sent over the serial line
    from reset; once they are all sent and ``frames`` frames are shown,
    capture a whole video frame, then send ``tail`` (e.g. a STATUS request)
    and collect the reply. Raises RuntimeError if the frames never show."""
    verilog_text = board_verilog(cfg=cfg, rom=rom)
    port_map = ports(verilog_text, "board")
    for name in ("clk", "rst", "pixel_clk", "pixel_rst", "uart_rx", "uart_tx", "tmds", "frames"):
        if name not in port_map:
            raise RuntimeError(f"the board system has no port {name}")
    exe = compile_cached(verilog_text, _harness(), top="board")
    if max_cycles is None:
        # the bytes, and three video frames for the drawing, the swap and the capture
        max_cycles = (len(line) + 16) * 10 * UART_DIVISOR + 4 * _CAPTURE * CORE_PER_PIXEL
    with tempfile.TemporaryDirectory(prefix="hshade-board-") as tmp:
        paths = [os.path.join(tmp, name) for name in ("line.bin", "tail.bin", "sym.bin", "tx.txt")]
        pathlib.Path(paths[0]).write_bytes(bytes(line))
        pathlib.Path(paths[1]).write_bytes(bytes(tail))
        proc = subprocess.run([str(exe), paths[0], paths[1], str(frames), str(_CAPTURE),
                               str(max_cycles), str(UART_DIVISOR), paths[2], paths[3]],
                              capture_output=True, text=True)
        summary = [line for line in proc.stdout.splitlines() if line.startswith("C ")]
        if not summary:
            raise RuntimeError(f"the board simulation failed: {proc.stderr.strip()}")
        cycles, shown_at, counted = (int(v) for v in summary[-1].split()[1:])
        if proc.returncode != 0:
            raise RuntimeError(f"the board showed {counted} of {frames} frames in "
                               f"{cycles} core cycles")
        raw = np.fromfile(paths[2], dtype=np.uint32)
        events = pathlib.Path(paths[3]).read_text().split("\n")
    symbols = np.stack([(raw >> (10 * k)) & 0x3FF for k in range(3)], axis=1)
    return BoardRun(symbols=symbols, reply=uart_bytes(events, UART_DIVISOR), cycles=cycles,
                    shown_at=shown_at, frames=counted)


def _level_at(changes, cycle):
    """The line's level at ``cycle``: the last change at or before it (idle
    high before the first)."""
    k = bisect.bisect_right(changes, (cycle, 2)) - 1
    return 1 if k < 0 else changes[k][1]


def uart_bytes(events, divisor):
    """The bytes of a serial line from its level changes (``"cycle level"``
    lines, idle high before the first), 8N1 at ``divisor`` cycles a bit,
    each bit sampled at its middle; a character without its stop bit is
    skipped."""
    changes = [tuple(int(v) for v in e.split()) for e in events if e.strip()]
    out, k = bytearray(), 0
    while k < len(changes):
        start, level = changes[k]
        if level != 0:
            k += 1
            continue
        bits = [_level_at(changes, start + divisor * b + divisor // 2) for b in range(10)]
        if bits[0] == 0 and bits[9] == 1:
            out.append(sum(bit << i for i, bit in enumerate(bits[1:9])))
        # the next start edge comes after this character's stop bit's middle
        stop = start + divisor * 10 - divisor // 2
        while k < len(changes) and changes[k][0] < stop:
            k += 1
    return bytes(out)


def doubled(picture):
    """Each pixel of ``picture`` (h, w, ...) as 2 x 2."""
    return np.repeat(np.repeat(picture, 2, axis=0), 2, axis=1)


def expected_screen(rgb):
    """What the monitor shows of a FB_WIDTH x FB_HEIGHT frame of 8-bit
    ``rgb``: its RGB565 words as the screen's 8-bit channels, doubled."""
    rgb = np.asarray(rgb)
    if rgb.shape[:2] != (FB_HEIGHT, FB_WIDTH):
        raise ValueError(f"a board frame is {FB_WIDTH} x {FB_HEIGHT}, not "
                         f"{rgb.shape[1]} x {rgb.shape[0]}")
    return doubled(rgb565_to_888(rgb565(rgb)))


def model_frame(commands, cfg=None):
    """The model's FB_WIDTH x FB_HEIGHT frame (8-bit rgb) of a board
    frame's tiled ``commands``, assembled from its read-outs."""
    cfg = ShaderConfig.make(cfg)
    grid = TileGrid(FB_WIDTH, FB_HEIGHT, cfg.width, cfg.height)
    rgb, _ = assemble(shade(commands, cfg).frames, grid)
    return rgb


@dataclass
class ScreenCheck:
    """A decoded screen against the model's: the screen, the picture
    expected, and the pixels that differ (a boolean mask)."""
    screen: object
    expected: np.ndarray
    differ: np.ndarray

    @property
    def mismatches(self):
        return int(self.differ.sum())

    def first_mismatch(self):
        """``(x, y, shown, expected)`` of the first pixel that differs in
        raster order, or None."""
        ys, xs = np.nonzero(self.differ)
        if not len(ys):
            return None
        y, x = int(ys[0]), int(xs[0])
        return x, y, tuple(self.screen.picture[y, x]), tuple(self.expected[y, x])


def check_screen(run, rgb):
    """``run``'s decoded screen against the frame ``rgb`` (8-bit, FB_WIDTH x
    FB_HEIGHT) as the monitor should show it; raises CosimMismatch if the
    video timing is not the mode's (800 x 525, its sync positions)."""
    screen = run.screen()
    if not screen.as_expected or screen.extra_periods or screen.invalid_symbols:
        raise CosimMismatch(f"the board's video is not 640 x 480 at 60 Hz: {screen.h_total} x "
                            f"{screen.v_total}, hsync at {screen.h_sync_start} for "
                            f"{screen.h_sync}, vsync at line {screen.v_sync_start} for "
                            f"{screen.v_sync}, {screen.invalid_symbols} invalid symbols")
    expected = expected_screen(rgb)
    return ScreenCheck(screen, expected, np.any(screen.picture != expected, axis=-1))


def simulate_scene(scene, mode, *, spin=0.0, rom=False, cfg=None):
    """One board frame of ``scene`` in ``mode`` through the simulated board:
    sent over the serial line (or, with ``rom``, baked into the ROM and
    nothing sent), then a STATUS request. Returns the run, its
    :class:`ScreenCheck` against the model and the status reply's packets."""
    commands = board_frame_commands(scene, mode, spin=spin)
    stream = frame_stream(commands)
    run = simulate_board(b"" if rom else stream, tail=status_request(), cfg=cfg,
                         rom=stream if rom else None)
    return run, check_screen(run, model_frame(commands, cfg))
