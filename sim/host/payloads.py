"""Payloads to and from bits: a dict (or list, or int) of a layout's
fields packed into the integer its signal holds, each field at its layout
offset, and back. The word codec (:mod:`.words`) and every engine pack and
unpack through these, so a command or a fragment has one bit layout: the
RTL's."""

from amaranth.hdl import Shape
from amaranth.lib import data


__all__ = ["pack", "unpack", "unpacker"]


def _shape(shape):
    return shape if isinstance(shape, data.Layout) else Shape.cast(shape)


def _width(shape):
    return shape.size if isinstance(shape, data.Layout) else shape.width


def pack(shape, payload, *, path=""):
    """The raw bits of ``payload``: an int, a dict for a struct layout, a list
    (or a dict by index) for an array layout.

    A value that does not fit its field's shape raises ``ValueError`` naming
    the field's path (``body.triangle.v[1].x``, below ``path``) rather than
    being cut to the field's bits, which would send another value silently."""
    shape = _shape(shape)
    if isinstance(shape, data.UnionLayout):
        # a union takes the one member given (none: all zeros)
        raw = 0
        for name, fld in shape:
            if name in payload:
                raw |= pack(fld.shape, payload[name], path=_member(path, shape, name))
        return raw
    if isinstance(shape, data.Layout):
        raw = 0
        for name, fld in shape:
            bits = pack(fld.shape, payload[name], path=_member(path, shape, name))
            raw |= bits << fld.offset
        return raw
    value = int(payload)
    lo, hi = _bounds(shape)
    if not lo <= value <= hi:
        raise ValueError(f"{path or 'value'} = {value} does not fit {shape!r} ({lo}..{hi})")
    return value & ((1 << shape.width) - 1)


def _member(path, layout, name):
    """The path of field ``name`` of ``layout``: ``path[name]`` in an array,
    ``path.name`` in a struct or union."""
    if isinstance(layout, data.ArrayLayout):
        return f"{path}[{name}]"
    return f"{path}.{name}" if path else name


def _bounds(shape):
    if shape.width == 0:
        return 0, 0
    if shape.signed:
        return -(1 << (shape.width - 1)), (1 << (shape.width - 1)) - 1
    return 0, (1 << shape.width) - 1


def unpack(shape, raw):
    """Inverse of :func:`pack`: signed fields come back negative, arrays as
    lists, structs as dicts."""
    shape = _shape(shape)
    if isinstance(shape, data.Layout):
        fields = {name: unpack(fld.shape, (raw >> fld.offset) & ((1 << _width(_shape(fld.shape))) - 1))
                  for name, fld in shape}
        return list(fields.values()) if isinstance(shape, data.ArrayLayout) else fields
    if shape.signed and raw >> (shape.width - 1):
        return raw - (1 << shape.width)
    return raw


def unpacker(shape):
    """A function equal to ``lambda raw: unpack(shape, raw)``, compiled for
    the layout (the Verilator engine's events, unpacked one by one, took
    longer than the simulation itself)."""
    source = f"lambda raw: {_unpack_expr(_shape(shape), 0)}"
    return eval(compile(source, f"<unpacker {shape!r}>", "eval"))


def _unpack_expr(shape, offset):
    if isinstance(shape, data.Layout):
        items = [(name, _unpack_expr(_shape(fld.shape), offset + fld.offset))
                 for name, fld in shape]
        if isinstance(shape, data.ArrayLayout):
            return "[" + ", ".join(expr for _, expr in items) + "]"
        return "{" + ", ".join(f"{name!r}: {expr}" for name, expr in items) + "}"
    width = _width(shape)
    field = f"((raw >> {offset}) & {(1 << width) - 1})"
    if shape.signed and width:
        return f"({field} - (((raw >> {offset + width - 1}) & 1) << {width}))"
    return field
