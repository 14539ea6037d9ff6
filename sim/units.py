"""The units that ``hshade generate --unit NAME`` can write, by name."""

import importlib


__all__ = ["UNITS", "DEFAULT_UNIT", "build_unit", "parse_params"]

#: name -> (module, class, Verilog top name)
UNITS = {
    "log2": ("hshade.hdl.log2", "Log2Unit"),
    "exp2": ("hshade.hdl.exp2", "Exp2Unit"),
    "divider": ("hshade.hdl.divider", "DividerUnit"),
    "power": ("hshade.hdl.power", "PowerUnit"),
    "light": ("hshade.hdl.light", "LightUnit"),
    "raster": ("hshade.hdl.raster", "Rasterizer"),
    "depth": ("hshade.hdl.depth", "DepthUnit"),
    "shader": ("hshade.hdl.shader", "ShadingModule"),
}

#: What ``hshade generate`` writes without ``--unit``: the whole module.
DEFAULT_UNIT = "shader"


def build_unit(name, params=None):
    """Construct unit ``name`` with keyword ``params``.

    Raises ``ValueError`` for an unknown name, and whatever the unit raises
    for a bad parameter (``ValueError``/``TypeError`` with the value).
    """
    if name not in UNITS:
        raise ValueError(f"unknown unit {name!r}; choose from {', '.join(UNITS)}")
    module, cls = UNITS[name]
    unit_cls = getattr(importlib.import_module(module), cls)
    try:
        return unit_cls(**(params or {}))
    except TypeError as exc:
        if "unexpected keyword argument" in str(exc):
            bad = str(exc).split("argument")[-1].strip()
            raise ValueError(f"unit {name!r} has no parameter {bad}") from None
        raise


def _parse_value(text):
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        return int(text, 0)
    except ValueError:
        return text


def parse_params(items):
    """``["key=value", ...]`` to a dict; integers and true/false are converted."""
    params = {}
    for item in items or ():
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--param wants key=value, not {item!r}")
        params[key.strip()] = _parse_value(value.strip())
    return params
