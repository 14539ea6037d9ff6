"""The board system's host side: building the board's bitstream, sending it frames over the serial line, and its whole top simulated to a decoded screen (docs/board.md)."""
