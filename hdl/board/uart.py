"""The serial line's receiver and transmitter: 8N1, ``divisor`` clocks a bit.

A character is a start bit (0), eight data bits, least significant first,
and a stop bit (1); the line idles high. The board runs it at
:data:`~hshade.formats.board.BAUD`, :data:`~hshade.formats.board.UART_DIVISOR`
core clocks a bit.

The receiver times every sample from the start bit's falling edge, so the
sender's clock may differ from ours: a sample drifts by the rate error times
9.5 bits by the stop bit, and at 2 % that is under a fifth of a bit, well
inside the half bit the mid-bit sample has on either side (less the one
clock by which the edge is seen late).
"""

from amaranth.hdl import Cat, Module, Signal
from amaranth.lib import data, stream, wiring
from amaranth.lib.cdc import FFSynchronizer
from amaranth.lib.wiring import In, Out


__all__ = ["RX_BYTE", "MIN_DIVISOR", "CHARACTER_BITS", "check_divisor", "UartRx", "UartTx"]

#: One received character: its data, and ``error`` high if its stop bit
#: was sampled low (a framing error: the data cannot be trusted).
RX_BYTE = data.StructLayout({"data": 8, "error": 1})

#: The fewest clocks a bit: the start check needs a clock or more before
#: mid-bit, and the sample one or more on each side of it for the edge's
#: one clock of uncertainty.
MIN_DIVISOR = 4

#: Bits on the line a character: start, eight data bits, stop.
CHARACTER_BITS = 10


def check_divisor(divisor):
    """Raise ValueError unless ``divisor`` is an integer of at least
    :data:`MIN_DIVISOR`."""
    if isinstance(divisor, bool) or not isinstance(divisor, int) or divisor < MIN_DIVISOR:
        raise ValueError(f"divisor must be an integer of at least {MIN_DIVISOR}, "
                         f"not {divisor!r}")


class UartRx(wiring.Component):
    """A serial receiver: one beat on ``o`` for every character on ``rx``.

    In the idle state a falling edge of the synchronized line starts a
    character. :attr:`start_delay` clocks later (mid-bit) the line must
    still be low, else the edge was a glitch and the receiver is idle
    again; from there every :attr:`bit_period` clocks it samples a data
    bit, eight times, and then the stop bit. Right after the stop bit's
    sample it is idle, so the next start edge, half a bit later at the
    full rate, is seen.

    Parameters
    ----------
    divisor : clocks a bit, at least :data:`MIN_DIVISOR` (keyword-only)

    Members
    -------
    rx : In(1)
        The line, asynchronous to the clock (synchronized inside).
    o : Out(stream.Signature(RX_BYTE, always_ready=True))
        One beat a character, ``valid`` for one clock. Always ready: a
        serial line has no flow control, so the consumer takes every beat.
    """
    rx: In(1)
    o: Out(stream.Signature(RX_BYTE, always_valid=False, always_ready=True))

    #: Flip-flops between the pin and the receiver's logic.
    SYNC_STAGES = 2

    def __init__(self, *, divisor):
        check_divisor(divisor)
        self.divisor = divisor
        super().__init__()

    @property
    def bit_period(self):
        """Clocks a bit."""
        return self.divisor

    @property
    def start_delay(self):
        """Clocks from the start edge seen to the start bit's sample: the
        most under half a bit. The synchronizer sees an edge up to a clock
        after it happens, half a clock on average, so the samples fall at
        mid-bit on average (within half a clock when ``divisor`` is even).
        A low pulse this long or shorter is a glitch."""
        return (self.divisor - 1) // 2

    @property
    def latency(self):
        """Clocks from the pin's start edge to the character's beat: the
        synchronizer, the start check, nine bits to the stop bit's sample
        and the beat's register."""
        return self.SYNC_STAGES + self.start_delay + 9 * self.divisor + 1

    def elaborate(self, platform):
        m = Module()
        line = Signal(init=1, name="rx_sync")
        m.submodules.sync = FFSynchronizer(self.rx, line, init=1, stages=self.SYNC_STAGES)
        last = Signal(init=1, name="rx_last")
        m.d.sync += last.eq(line)

        count = Signal(range(self.divisor), name="bit_count")
        index = Signal(range(8), name="bit_index")
        # The shift register is the beat's data: it holds still from the
        # last data bit's sample to the next character's first, well past
        # the one clock the beat is valid, so it needs no copy.
        shift = Signal(8, name="rx_shift", reset_less=True)
        error = Signal(name="rx_error", reset_less=True)
        m.d.comb += [self.o.payload.data.eq(shift), self.o.payload.error.eq(error)]
        m.d.sync += self.o.valid.eq(0)
        # one down-counter times every wait; each state reloads it when it
        # reaches zero, at a sample
        at_sample = count == 0
        with m.If(~at_sample):
            m.d.sync += count.eq(count - 1)

        with m.FSM(name="rx_state"):
            with m.State("IDLE"):
                with m.If(last & ~line):
                    m.d.sync += count.eq(self.start_delay - 1)
                    m.next = "START"
            with m.State("START"):
                with m.If(at_sample & line):
                    m.next = "IDLE"
                with m.Elif(at_sample):
                    m.d.sync += [count.eq(self.divisor - 1), index.eq(0)]
                    m.next = "DATA"
            with m.State("DATA"):
                with m.If(at_sample):
                    m.d.sync += [count.eq(self.divisor - 1), index.eq(index + 1),
                                 shift.eq(Cat(shift[1:], line))]
                    with m.If(index == 7):
                        m.next = "STOP"
            with m.State("STOP"):
                with m.If(at_sample):
                    m.d.sync += [self.o.valid.eq(1), error.eq(~line)]
                    m.next = "IDLE"
        return m


class UartTx(wiring.Component):
    """A serial transmitter: each byte taken from ``i`` sent as one
    character on ``tx``.

    ``i.ready`` is high while the line is idle and in the last clock of a
    stop bit, so a byte waiting then is taken and its start bit follows
    the stop bit at once: with bytes waiting, characters go back to back,
    :attr:`character_period` clocks each.

    Parameters
    ----------
    divisor : clocks a bit, at least :data:`MIN_DIVISOR` (keyword-only)

    Members
    -------
    i : In(stream.Signature(8))
    tx : Out(1, init=1)
        The line, driven by a register (no glitch on the pin); high at
        idle and after reset.
    """
    i: In(stream.Signature(8))
    tx: Out(1, init=1)

    def __init__(self, *, divisor):
        check_divisor(divisor)
        self.divisor = divisor
        super().__init__()

    @property
    def bit_period(self):
        """Clocks a bit."""
        return self.divisor

    @property
    def character_period(self):
        """Clocks a character."""
        return CHARACTER_BITS * self.divisor

    def elaborate(self, platform):
        m = Module()
        # bits of the character still to start after the one on the line;
        # the register fills with ones, so the line is high once it is empty
        rest = Signal(CHARACTER_BITS - 1, init=~0, name="tx_rest")
        left = Signal(range(CHARACTER_BITS + 1), name="tx_bits")   # 0: idle
        count = Signal(range(self.divisor), name="tx_count")
        bit_ends = count == 0
        m.d.comb += self.i.ready.eq((left == 0) | ((left == 1) & bit_ends))

        with m.If(self.i.valid & self.i.ready):
            m.d.sync += [self.tx.eq(0), rest.eq(Cat(self.i.payload, 1)),
                         left.eq(CHARACTER_BITS), count.eq(self.divisor - 1)]
        with m.Elif(left != 0):
            with m.If(bit_ends):
                m.d.sync += [self.tx.eq(rest[0]), rest.eq(Cat(rest[1:], 1)),
                             left.eq(left - 1), count.eq(self.divisor - 1)]
            with m.Else():
                m.d.sync += count.eq(count - 1)
        return m
