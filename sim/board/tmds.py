"""A DVI receiver in NumPy: TMDS symbols to control bits and bytes, and a
capture of the three channels to the screen's timing and picture.

It is written from the DVI 1.0 specification's decoding rule alone and
imports nothing of the gateware (:mod:`hshade.hdl.board.video`), so that
the simulated board's screen checks the encoder instead of repeating it.

Decoding a data symbol ``q``: bit 9 set means bits 0..7 were sent
inverted; with them restored, bit 8 set means ``D[i] = q[i] XOR q[i-1]``,
clear means XNOR, and ``D[0] = q[0]``. The four control tokens
(:data:`~hshade.formats.board.TMDS_CONTROL`) carry ``C0``, ``C1`` and no
byte. Every symbol is decoded through tables of all 1024 symbols, made once
here, so a capture of two VGA frames (840,000 symbols a channel) takes
milliseconds.
"""

from dataclasses import dataclass

import numpy as np

from ...formats.board import TMDS_CONTROL, VGA_640X480, VideoTiming


__all__ = ["SYMBOLS", "transition_minimized", "decode_symbols", "valid_symbols", "Screen",
           "decode_screen"]

#: Distinct 10-bit symbols.
SYMBOLS = 1 << 10


def transition_minimized(byte):
    """The specification's first encoding stage of ``byte``: 9 bits, bit 8
    set when the XOR chain was chosen, clear for XNOR (more than four ones,
    or four with bit 0 clear). Used here only to tell which symbols an
    encoder can send (:func:`valid_symbols`)."""
    ones = bin(byte).count("1")
    xnor = ones > 4 or (ones == 4 and not byte & 1)
    word = byte & 1
    for i in range(1, 8):
        bit = ((word >> (i - 1)) ^ (byte >> i) ^ xnor) & 1
        word |= bit << i
    return word | (0 if xnor else 1 << 8)


def _decode_data(symbol):
    """The byte a data symbol carries, by the specification's decoder."""
    word = (symbol & 0xFF) ^ (0xFF if symbol >> 9 & 1 else 0)
    xor = symbol >> 8 & 1
    byte = word & 1
    for i in range(1, 8):
        bit = ((word >> i) ^ (word >> (i - 1)) ^ (0 if xor else 1)) & 1
        byte |= bit << i
    return byte


def _is_data_code(symbol):
    """Whether an encoder sends ``symbol`` for some byte: bits 0..8 (bits
    0..7 restored) must be the first stage of the byte they decode to, and
    a word with as many ones as zeros is sent only as bit 9 = NOT bit 8
    (the balancing stage's choice when the disparity does not matter)."""
    word = symbol & 0x1FF
    if symbol >> 9 & 1:
        word ^= 0xFF
    if transition_minimized(_decode_data(symbol)) != word:
        return False
    balanced = bin(word & 0xFF).count("1") == 4
    return not balanced or (symbol >> 9 & 1) != (symbol >> 8 & 1)


def _tables():
    is_control = np.zeros(SYMBOLS, dtype=bool)
    control = np.zeros((SYMBOLS, 2), dtype=np.uint8)
    data = np.zeros(SYMBOLS, dtype=np.uint8)
    valid = np.zeros(SYMBOLS, dtype=bool)
    for symbol in range(SYMBOLS):
        data[symbol] = _decode_data(symbol)
        valid[symbol] = _is_data_code(symbol)
    for index, token in enumerate(TMDS_CONTROL):
        is_control[token] = valid[token] = True
        control[token] = (index & 1, index >> 1)
        data[token] = 0
    return is_control, control, data, valid


_IS_CONTROL, _CONTROL, _DATA, _VALID = _tables()


def _symbol_array(symbols, name="symbols"):
    array = np.asarray(symbols)
    if array.ndim != 1 or not np.issubdtype(array.dtype, np.integer):
        raise ValueError(f"{name} must be a 1-D array of integers, not {array.dtype} of "
                         f"shape {array.shape}")
    if array.size and (array.min() < 0 or array.max() >= SYMBOLS):
        raise ValueError(f"{name} must be 10-bit symbols (0..{SYMBOLS - 1}), "
                         f"not {array.min()}..{array.max()}")
    return array.astype(np.intp)


def decode_symbols(symbols):
    """Decode 10-bit TMDS ``symbols`` (a 1-D integer array).

    Returns ``(is_control, control_bits, data)``: ``is_control`` (bool)
    marks the four control tokens; ``control_bits`` (uint8, shape
    ``(n, 2)``) is ``(C0, C1)`` of a token and ``(0, 0)`` elsewhere;
    ``data`` (uint8) is the byte of every other symbol (by the decoding
    rule, whether or not an encoder sends that symbol: see
    :func:`valid_symbols`) and 0 for a token.
    """
    index = _symbol_array(symbols)
    return _IS_CONTROL[index], _CONTROL[index], _DATA[index]


def valid_symbols(symbols):
    """Which ``symbols`` a DVI transmitter can send: a control token or one
    of the 460 data codes (the other 560 decode to a byte too, but only
    noise or a non-DVI period, such as HDMI's TERC4, makes them)."""
    return _VALID[_symbol_array(symbols)]


@dataclass
class Screen:
    """What a capture shows: the timing measured from it and one frame.

    Horizontal numbers are pixels from a line's first active pixel, vertical
    numbers lines from a frame's first active line, both as in
    :class:`~hshade.formats.board.VideoTiming`.

    Attributes
    ----------
    h_total, v_total : pixels a line, lines a frame
    h_active, v_active : the data-enable area
    h_sync_start, h_sync : where HSYNC (blue ``C0``) becomes active, and
        for how many pixels
    v_sync_start, v_sync : the same for VSYNC (blue ``C1``), in lines
    vsync_x : the pixel of the line where VSYNC becomes active (0 in the
        VESA timing)
    hsync_active, vsync_active : each sync's active level
    frame_start : the capture's index of the picture's first pixel
    extra_periods : anything a DVI source does not send: a run of data
        symbols that is not a line of the picture (HDMI's data islands and
        guard bands), channels that disagree on data enable, or control
        bits set on green or red (HDMI's preambles)
    invalid_symbols : symbols of the three channels that are neither a
        control token nor a data code (:func:`valid_symbols`)
    picture : (v_active, h_active, 3) uint8, red, green, blue
    as_expected : the timing is the one ``decode_screen`` was given
    """
    h_total: int
    v_total: int
    h_active: int
    v_active: int
    h_sync_start: int
    h_sync: int
    v_sync_start: int
    v_sync: int
    vsync_x: int
    hsync_active: int
    vsync_active: int
    frame_start: int
    extra_periods: bool
    invalid_symbols: int
    picture: np.ndarray
    as_expected: bool = False

    @property
    def timing(self):
        """The measured mode as a :class:`VideoTiming` (both syncs must
        share a polarity, as VideoTiming's do)."""
        if self.hsync_active != self.vsync_active:
            raise ValueError(f"the syncs' active levels differ (hsync {self.hsync_active}, "
                             f"vsync {self.vsync_active}): not a VideoTiming")
        return VideoTiming(
            h_active=self.h_active, h_front=self.h_sync_start - self.h_active,
            h_sync=self.h_sync, h_back=self.h_total - self.h_sync_start - self.h_sync,
            v_active=self.v_active, v_front=self.v_sync_start - self.v_active,
            v_sync=self.v_sync, v_back=self.v_total - self.v_sync_start - self.v_sync,
            sync_active=self.hsync_active)


class _Runs:
    """The runs of True in a boolean array: ``start``, ``stop`` (exclusive)
    and whether each is whole (neither end at the capture's edge)."""

    def __init__(self, mask):
        edges = np.diff(np.concatenate(([0], mask.view(np.int8), [0])))
        self.start = np.flatnonzero(edges == 1)
        self.stop = np.flatnonzero(edges == -1)
        self.whole = (self.start > 0) & (self.stop < mask.size)

    @property
    def length(self):
        return self.stop - self.start


def _mode(values, what):
    """The most common of ``values`` (the smallest on a tie)."""
    if values.size == 0:
        raise ValueError(f"the capture holds no whole frame: no {what} to measure")
    found, counts = np.unique(values, return_counts=True)
    return int(found[np.argmax(counts)])


def _sync_levels(control, bits, data_runs):
    """A sync's level on every symbol, and its active level.

    During data enable DVI sends no sync; the level there is taken as
    inactive, which is the level of the control symbols next to the
    picture's lines (the porches)."""
    beside = np.concatenate((data_runs.start[data_runs.start > 0] - 1,
                             data_runs.stop[data_runs.stop < control.size]))
    beside = beside[control[beside]]
    if beside.size == 0:
        raise ValueError("the capture holds no whole frame: no blanking beside a data run")
    inactive = int(np.round(bits[beside].mean()))
    return np.where(control, bits, inactive), 1 - inactive


def _picture_lines(rises, first, h_total, size):
    """The rises of the picture's lines from ``rises[first]`` (each a line,
    ``h_total`` after the one before), checked to end inside the capture."""
    steps = np.diff(rises[first:]) == h_total
    count = 1 + (int(np.argmin(steps)) if steps.size and not steps.all() else steps.size)
    lines = rises[first:first + count]
    if lines[-1] + h_total >= size:
        raise ValueError(f"the capture holds no whole frame: it ends (after {size} symbols) "
                         f"inside the frame starting at symbol {rises[first]}")
    return lines


def _frame_lines(vsync_runs, rises, lines, h_total):
    """Lines a frame: between the first two VSYNC pulses that start inside
    the capture, else from the picture's first line to the next frame's."""
    starts = vsync_runs.start[vsync_runs.start > 0]
    if starts.size >= 2:
        span = starts[1] - starts[0]
    else:
        after = vsync_runs.start[vsync_runs.start > lines[-1]]
        later = rises[rises > after[0]] if after.size else rises[:0]
        if later.size == 0:
            raise ValueError("the capture holds no whole frame: fewer than two VSYNC pulses "
                             "and no frame start after its picture")
        span = later[0] - lines[0]
    if span % h_total:
        raise ValueError(f"a frame of {span} symbols is not a whole number of "
                         f"{h_total}-symbol lines")
    return int(span // h_total)


def _extra_periods(channels, data_runs, lines, h_active, h_total):
    """Whether the capture holds more than DVI's video and four tokens."""
    (blue_control, _), *others = channels
    for control, bits in others:
        if np.any(control != blue_control) or np.any(bits[control]):
            return True
    whole = data_runs.whole
    stray = ((data_runs.length[whole] != h_active)
             | ((data_runs.start[whole] - lines[0]) % h_total != 0))
    return bool(stray.any())


def decode_screen(blue, green, red, timing=VGA_640X480):
    """Measure the timing of a capture and take its first whole frame.

    ``blue``, ``green`` and ``red`` are one symbol a pixel clock each, as
    long as each other: at least a whole frame and a bit, starting
    anywhere (two frames always do). The frame is the one whose first
    active pixel is the first after a VSYNC seen in the capture. ``timing``
    is the mode expected (:attr:`Screen.as_expected`); everything else is
    measured. Data enable is read from the blue channel (a symbol other
    than a token), the syncs from its tokens; a sync's inactive level is
    the one on the tokens beside the picture's lines, so a mode needs a
    horizontal porch (every VESA mode has both). Raises ``ValueError``
    when the capture holds no whole frame.
    """
    if not isinstance(timing, VideoTiming):
        raise TypeError(f"timing must be a VideoTiming, not {timing!r}")
    blue, green, red = (_symbol_array(s, name) for s, name in
                        ((blue, "blue"), (green, "green"), (red, "red")))
    if not blue.size == green.size == red.size:
        raise ValueError(f"the channels' captures differ in length: blue {blue.size}, "
                         f"green {green.size}, red {red.size}")
    decoded = [decode_symbols(s) for s in (blue, green, red)]
    control, bits, _ = decoded[0]
    data_runs = _Runs(~control)
    rises = data_runs.start[data_runs.start > 0]
    h_total = _mode(np.diff(rises), "two data-enable runs")

    hsync, hsync_active = _sync_levels(control, bits[:, 0], data_runs)
    vsync, vsync_active = _sync_levels(control, bits[:, 1], data_runs)
    vsync_runs = _Runs(vsync == vsync_active)
    seen = np.flatnonzero(vsync == vsync_active)
    first = np.searchsorted(rises, seen[0]) if seen.size else rises.size
    if first >= rises.size:
        raise ValueError("the capture holds no whole frame: no data enable after a VSYNC")
    lines = _picture_lines(rises, first, h_total, blue.size)
    v_total = _frame_lines(vsync_runs, rises, lines, h_total)
    origin = int(lines[0])

    hsync_runs = _Runs(hsync == hsync_active)
    vsync_start = _mode((vsync_runs.start[vsync_runs.start > 0] - origin) % (h_total * v_total),
                        "VSYNC start")
    h_active = int(data_runs.length[np.searchsorted(data_runs.start, origin)])
    picture = np.stack([decoded[c][2][lines[:, None] + np.arange(h_active)] for c in (2, 1, 0)],
                       axis=-1)
    screen = Screen(
        h_total=h_total, v_total=v_total, h_active=h_active, v_active=lines.size,
        h_sync_start=_mode((hsync_runs.start[hsync_runs.start > 0] - origin) % h_total,
                           "HSYNC start"),
        h_sync=_mode(hsync_runs.length[hsync_runs.whole], "whole HSYNC pulse"),
        v_sync_start=vsync_start // h_total,
        v_sync=_mode(vsync_runs.length[vsync_runs.whole], "whole VSYNC pulse") // h_total,
        vsync_x=vsync_start % h_total, hsync_active=hsync_active, vsync_active=vsync_active,
        frame_start=origin,
        extra_periods=_extra_periods([d[:2] for d in decoded], data_runs, lines, h_active,
                                     h_total),
        invalid_symbols=int(sum(np.count_nonzero(~valid_symbols(s)) for s in (blue, green, red))),
        picture=picture)
    screen.as_expected = (screen.hsync_active == screen.vsync_active
                          and screen.timing == timing)
    return screen
