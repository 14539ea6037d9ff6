"""The register stages that drive a stream: when one may load
(:func:`can_take`), and its payload registers, which do not reset."""

from amaranth.hdl import Cat, Shape, Signal
from amaranth.lib import data


__all__ = ["can_take", "payload_register", "layout_leaves", "field_registers"]


def can_take(o):
    """``~o.valid | o.ready``: the register stage that drives stream ``o``
    may load a new item this cycle, because it is empty or its item leaves
    now. It is the one condition under which such a stage loads: a stalled
    output (``o.valid & ~o.ready``) must keep its payload, and an empty or
    draining stage must not wait, or the stream would lose its full rate."""
    return ~o.valid | o.ready


def payload_register(m, payload, *, name):
    """A register without reset that drives a port's ``payload``: the
    port's own signal would reset, and a payload is data (see
    :class:`Stage`). Assign the returned register, not the port."""
    reg = Signal(payload.shape(), name=name, reset_less=True)
    m.d.comb += payload.eq(reg)
    return reg


def layout_leaves(layout, offset=0, path=()):
    """``(offset, shape, path)`` of each field of ``layout`` (a layout or a
    ``data.Struct`` class) that is not a struct or an array, in layout
    order; ``path`` holds the field names and array indices (ints) from
    the top. A union is one leaf: its members overlap."""
    if isinstance(layout, type) and issubclass(layout, data.Struct):
        layout = data.Layout.cast(layout)
    if isinstance(layout, (data.StructLayout, data.ArrayLayout)):
        for key, field in layout:
            yield from layout_leaves(field.shape, offset + field.offset, path + (key,))
    else:
        yield offset, Shape.cast(layout), path


def field_registers(m, payload, *, name):
    """Like :func:`payload_register`, but one register for each field: a
    record written field by field under different conditions then has a
    multiplexer per field, not one as wide as the record for each
    condition (which a simulator evaluates whole, word by word). Returns a
    :class:`~amaranth.lib.data.View` of the registers; assign its fields."""
    layout = payload.shape()
    parts, at = [], 0
    for offset, shape, path in sorted(layout_leaves(layout), key=lambda leaf: leaf[0]):
        if offset > at:                    # padding: bits no field owns
            parts.append(Signal(offset - at, name=f"{name}_pad{at}", reset_less=True))
        parts.append(Signal(shape.width, name="_".join(map(str, (name,) + path)),
                            reset_less=True))
        at = offset + shape.width
    if layout.size > at:
        parts.append(Signal(layout.size - at, name=f"{name}_pad{at}", reset_less=True))
    view = data.View(layout, Cat(*parts))
    m.d.comb += payload.eq(view)
    return view
