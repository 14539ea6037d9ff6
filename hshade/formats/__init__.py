"""Every number format, unit configuration and table of hshade, defined once.

The RTL (:mod:`hshade.hdl`) and the model (:mod:`hshade.model`) both import
this package, so the two can only disagree in arithmetic, never in a constant.
Import the names from the package itself (``from hshade.formats import X``);
its modules, each importing only those listed above it:

==========  ==================================================================
``fixed``   :class:`Fixed` and the fixed-point convention; the shared formats
            (NORMAL, DOT, INTENSITY, SCREEN_DEPTH), :func:`quantize_unit`, the
            width helpers and the parameter checks
``tables``  :class:`InterpTable`, :func:`log2_table`, :func:`exp2_table`
``arith``   :class:`Log2Config`, :class:`Exp2Config`, :class:`DividerConfig`,
            :class:`PowerConfig`
``light``   the light unit's formats (COEF, DOT_SUM, NORM_DOT, COLOR_SUM) and
            :class:`LightConfig`
``raster``  the screen, frame and tile formats, the rasterizer's constants,
            :class:`RasterConfig` and :class:`DepthConfig`
``shader``  the shading module's modes, op codes, adaptive-test limit, and
            build choices (pixel interval, light units) with their defaults
``module``  :class:`ShaderConfig`, every parameter of the shading module in
            one frozen record
==========  ==================================================================
"""

from .fixed import (DOT, INTENSITY, NORMAL, SCREEN_DEPTH, Fixed, quantize_unit, signed_width,
                    unsigned_width)
from .tables import InterpTable, exp2_table, log2_table
from .arith import DividerConfig, Exp2Config, Log2Config, PowerConfig
from .light import COEF, COLOR_SUM, DOT_SUM, LIGHT_MAX_EXPONENT, NORM_DOT, LightConfig
from .raster import (ATTR, FRAME_XY, MAX_SUBPIXEL_BITS, MAX_VIEWPORT, RASTER_ATTRS, RASTER_CHANNELS,
                     RASTER_LANES, READOUT_XY, SCREEN, TILE_XY, DepthConfig, RasterConfig,
                     largest_frame_side, screen_format, tile_format)
from .shader import (DEFAULT_LIGHT_UNITS, DEFAULT_PIXEL_INTERVAL, DIFFUSE_LIMIT, DIFFUSE_LIMIT_BOUND,
                     LIGHT_UNITS, MODE_NAMES, MODE_NUMBERS, MODE_PASSES, OP_CODES, PIXEL_INTERVALS,
                     POLY_ID_WIDTH, check_build, check_diffuse_limit, diffuse_limit_thirds)
from .module import BUILD_PARAMS, ShaderConfig


# also importable from here, but not in __all__: unsigned_width (hdl/raster uses it)
__all__ = [
    "Fixed", "NORMAL", "DOT", "INTENSITY", "SCREEN_DEPTH", "quantize_unit",
    "Log2Config", "Exp2Config", "DividerConfig", "PowerConfig",
    "InterpTable", "log2_table", "exp2_table", "signed_width",
    "COEF", "DOT_SUM", "NORM_DOT", "COLOR_SUM", "LIGHT_MAX_EXPONENT", "LightConfig",
    "SCREEN", "FRAME_XY", "READOUT_XY", "TILE_XY", "ATTR", "MAX_SUBPIXEL_BITS", "screen_format",
    "tile_format", "largest_frame_side", "RASTER_ATTRS", "RASTER_CHANNELS", "RASTER_LANES", "RasterConfig",
    "DepthConfig", "MAX_VIEWPORT",
    "MODE_NAMES", "MODE_NUMBERS", "MODE_PASSES", "DIFFUSE_LIMIT", "DIFFUSE_LIMIT_BOUND",
    "check_diffuse_limit", "diffuse_limit_thirds",
    "OP_CODES", "POLY_ID_WIDTH",
    "PIXEL_INTERVALS", "LIGHT_UNITS", "DEFAULT_PIXEL_INTERVAL", "DEFAULT_LIGHT_UNITS",
    "check_build", "ShaderConfig", "BUILD_PARAMS",
]
