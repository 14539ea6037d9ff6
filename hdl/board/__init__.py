"""The board system: the shading module inside a ULX3S top, commands in over
the USB UART in framed packets, frames drawn into a double-buffered frame
buffer in block RAM and shown over DVI (docs/board.md)."""
