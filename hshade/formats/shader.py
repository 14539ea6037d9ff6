"""The shading module's modes, commands and builds: the mode and op-code
numbering, the adaptive test's limit, and the choices of pixel interval and
light units with their defaults."""

from fractions import Fraction

from .fixed import INTENSITY


__all__ = ["MODE_NAMES", "MODE_NUMBERS", "MODE_PASSES", "DIFFUSE_LIMIT", "DIFFUSE_LIMIT_BOUND",
           "check_diffuse_limit", "diffuse_limit_thirds",
           "OP_CODES", "POLY_ID_WIDTH",
           "PIXEL_INTERVALS", "LIGHT_UNITS", "DEFAULT_PIXEL_INTERVAL", "DEFAULT_LIGHT_UNITS",
           "check_build"]


# -- shading modes --------------------------------------------------------------

#: The shading modes by number (a triangle command's ``mode`` field), as the
#: CLI spells them: :class:`hshade.hdl.layouts.Mode` and
#: :mod:`hshade.model.vertex` are numbered from it.
MODE_NAMES = {0: "flat", 1: "gouraud", 2: "phong", 3: "htest", 4: "adaptive"}

#: The same, by name.
MODE_NUMBERS = {name: number for number, name in MODE_NAMES.items()}

#: Light passes a polygon of each mode needs in the vertex stage: the face
#: normal (flat), none (Phong), the three vertex normals (Gouraud, and the
#: H-test, whose passes are also its Gouraud intensities), and for the
#: adaptive test those three and the centroid normal, which a triangle
#: command of that mode carries in its ``face`` field.
MODE_PASSES = {0: 1, 1: 3, 2: 0, 3: 3, 4: 4}

#: The adaptive test's E: a polygon goes Phong when its centroid's lit
#: colour differs from the mean of its vertices' (what Gouraud shades there)
#: by more than this many LSB in a channel (docs/quality.md, "The adaptive
#: test"). The RTL compares |3 c - sum| with 3 E, so E is a whole number of
#: thirds of an LSB. The bound from the quality target alone is 2: a Gouraud
#: polygon whose error peaks at its centroid at E has an RMS error of about
#: 0.775 E over its pixels, and 42 dB against all-Phong is an RMS error of
#: 2.02 LSB, so E = 2 holds it with every polygon at its limit; measured,
#: that sends up to 75 % of the polygons to Phong. 19/3 is the smallest E,
#: in thirds, that keeps to 1/3 of the polygons Phong on ``sphere`` and
#: ``torus`` at n = 8, 32 and 128, the meshes it was tuned on; the others
#: are measured apart.
DIFFUSE_LIMIT = Fraction(19, 3)

#: The bound from the quality target alone (above), which the quality
#: report measures beside the tuned E.
DIFFUSE_LIMIT_BOUND = 2


def diffuse_limit_thirds(value):
    """The adaptive test's E as the RTL compares it, in thirds of an LSB
    (an int, 3 E), after :func:`check_diffuse_limit`."""
    check_diffuse_limit(value)
    return int(Fraction(value) * 3)


def check_diffuse_limit(value):
    """Raise a one-line error unless ``value`` is an E the test can
    compare with: a whole number of thirds of an LSB (an int or a
    :class:`~fractions.Fraction`, such as ``Fraction(19, 3)``) from 0 to 255."""
    if isinstance(value, bool) or not isinstance(value, (int, Fraction)):
        raise TypeError(f"diffuse_limit must be an int or a Fraction of thirds, not {value!r}")
    if (Fraction(value) * 3).denominator != 1:
        raise ValueError(f"diffuse_limit must be a whole number of thirds of an LSB, not {value}")
    if not 0 <= value <= INTENSITY.raw_max:
        raise ValueError(f"diffuse_limit must be from 0 to {INTENSITY.raw_max}, not {value}")


# -- commands -------------------------------------------------------------------

#: Command op codes by name (a command's ``op`` field):
#: :class:`hshade.hdl.shader.Op` and :mod:`hshade.model.shader` are
#: numbered from it.
OP_CODES = {"config": 0, "triangle": 1, "clear": 2, "read_out": 3}

#: Polygon ids (a fragment's ``poly``) wrap at this many bits.
POLY_ID_WIDTH = 16


# -- the module's rate and area -------------------------------------------------

#: ``pixel_interval``: cycles per pixel at steady state, the pixel light
#: unit's initiation interval (2: six multipliers shared over two cycles;
#: 1: twelve, one normal a cycle).
PIXEL_INTERVALS = (1, 2)

#: ``light_units``: 2, one for the vertex stage and one for the pixels;
#: 1, one time-shared by both (the paper's form).
LIGHT_UNITS = (1, 2)

#: The default build's: a pixel every two cycles, two light units (the
#: module's, the AXI4-Stream core's and the model's defaults).
DEFAULT_PIXEL_INTERVAL = 2
DEFAULT_LIGHT_UNITS = 2


def check_build(pixel_interval, light_units):
    """Raise a one-line ``ValueError`` naming a ``pixel_interval`` or
    ``light_units`` that no build has."""
    for name, value, choices in (("pixel_interval", pixel_interval, PIXEL_INTERVALS),
                                 ("light_units", light_units, LIGHT_UNITS)):
        if isinstance(value, bool) or value not in choices:
            raise ValueError(f"{name} must be {' or '.join(map(str, choices))}, not {value!r}")
