"""The units that ``hshade generate --unit NAME`` can write, by name."""

import gc
import importlib
import warnings

from amaranth.hdl import UnusedElaboratable


__all__ = ["UNITS", "DEFAULT_UNIT", "ParameterError", "build_unit", "construct", "parse_params"]

#: name -> (module, class)
UNITS = {
    "log2": ("hshade.hdl.log2", "Log2Unit"),
    "exp2": ("hshade.hdl.exp2", "Exp2Unit"),
    "divider": ("hshade.hdl.divider", "DividerUnit"),
    "power": ("hshade.hdl.power", "PowerUnit"),
    "light": ("hshade.hdl.light", "LightUnit"),
    "setup": ("hshade.hdl.raster", "TriangleSetup"),
    "raster": ("hshade.hdl.raster", "Rasterizer"),
    "depth": ("hshade.hdl.depth", "DepthUnit"),
    "shader": ("hshade.hdl.shader", "ShadingModule"),
}

#: What ``hshade generate`` writes without ``--unit``: the whole module.
DEFAULT_UNIT = "shader"


class ParameterError(ValueError):
    """A unit name or parameter that cannot be used: one line, naming it and
    the value (the user's error, not the unit's)."""


def build_unit(name, params=None):
    """Construct unit ``name`` with keyword ``params``.

    Raises :class:`ParameterError` for an unknown name or parameter, and for
    a value the unit's constructor refuses (its ``ValueError``/``TypeError``
    message kept).
    """
    if name not in UNITS:
        raise ParameterError(f"unknown unit {name!r}; choose from {', '.join(UNITS)}")
    module, cls = UNITS[name]
    return construct(getattr(importlib.import_module(module), cls), params or {}, what=name)


def construct(factory, params, *, what):
    """``factory(**params)``, a unit's or a configuration's constructor, with
    the ``ValueError``/``TypeError`` it raises for a parameter as a
    :class:`ParameterError` that names ``what`` and the parameters given.
    (These constructors check their parameters before anything else, so
    what they raise is about a value the user gave.)"""
    with warnings.catch_warnings():
        # a unit whose constructor raises is left half-made, and would warn
        # that it was never used whenever it is collected: collected here
        warnings.simplefilter("ignore", UnusedElaboratable)
        try:
            return factory(**params)
        except (TypeError, ValueError) as exc:
            error = _parameter_error(what, params, exc)
        gc.collect()
    raise error


def _parameter_error(what, params, exc):
    """The :class:`ParameterError` for what a constructor raised, with the
    parameters given (the field it names may be one left at its default,
    out of range for another's value). Not chained to ``exc``, which would
    keep the half-made unit alive."""
    message = str(exc)
    if isinstance(exc, TypeError) and "unexpected keyword argument" in message:
        bad = message.split("argument")[-1].strip()
        return ParameterError(f"unit {what!r} has no parameter {bad}")
    given = ", ".join(f"{key}={value!r}" for key, value in params.items())
    return ParameterError(f"{message} (unit {what} with {given})")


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
        if not sep or not key.strip():
            raise ParameterError(f"--param wants key=value, not {item!r}")
        params[key.strip()] = _parse_value(value.strip())
    return params
