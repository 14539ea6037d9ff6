"""The shading module's configuration: one frozen record of every parameter
of :class:`hshade.hdl.shader.ShadingModule`, which the RTL, the model, the
engines, the C header writer and the CLI's ``--param`` all take, so that a
default is written once."""

import numbers
from dataclasses import dataclass
from fractions import Fraction

from .light import LightConfig
from .raster import DepthConfig, RasterConfig, screen_format
from .shader import (DEFAULT_LIGHT_UNITS, DEFAULT_PIXEL_INTERVAL, DIFFUSE_LIMIT, POLY_ID_WIDTH,
                     check_build, check_diffuse_limit)


__all__ = ["ShaderConfig", "BUILD_PARAMS"]

#: The parameters that choose a build of the same module (its rate and its
#: light units): the host sends the same command stream to every build.
BUILD_PARAMS = ("pixel_interval", "light_units")


@dataclass(frozen=True)
class ShaderConfig:
    """The shading module's parameters, checked at construction (a bad one
    raises a one-line ``TypeError`` or ``ValueError`` naming it).

    width, height : the tile, its buffers' viewport, 1..2048 pixels
    normalize : the pixel light unit normalizes its interpolated normals
    vertex_fifo : the vertex stage's triangle FIFO, at least 2 entries
    subpixel_bits : fractional bits of the vertex positions, 0..8
    pixel_interval : cycles per pixel at steady state, 1 or 2
    light_units : 2 (the vertex stage's own and the pixels') or 1 (shared)
    diffuse_limit : the adaptive test's E, in thirds of an LSB
    """
    width: int = 64
    height: int = 64
    normalize: bool = True
    vertex_fifo: int = 16
    subpixel_bits: int = 0
    pixel_interval: int = DEFAULT_PIXEL_INTERVAL
    light_units: int = DEFAULT_LIGHT_UNITS
    diffuse_limit: Fraction = DIFFUSE_LIMIT

    def __post_init__(self):
        if not isinstance(self.normalize, bool):
            raise TypeError(f"normalize must be a bool, not {self.normalize!r}")
        if (isinstance(self.vertex_fifo, bool) or not isinstance(self.vertex_fifo, int)
                or self.vertex_fifo < 2):
            raise ValueError(f"vertex_fifo must be an integer of at least 2, "
                             f"not {self.vertex_fifo!r}")
        check_build(self.pixel_interval, self.light_units)
        check_diffuse_limit(self.diffuse_limit)
        self.raster                       # checks the viewport and the subpixel bits

    @classmethod
    def make(cls, cfg=None, **params):
        """``cfg``, or a configuration of ``params`` (the defaults for the
        rest): the constructors' ``cfg=None, **params`` convention. Both at
        once is refused."""
        if cfg is None:
            return cls(**params)
        if not isinstance(cfg, cls):
            raise TypeError(f"cfg must be a ShaderConfig, not {cfg!r}")
        if params:
            raise TypeError(f"give a ShaderConfig or its parameters, not both "
                            f"({', '.join(sorted(params))})")
        return cfg

    @classmethod
    def of(cls, params):
        """``params`` as a configuration: itself; the viewport of a
        :class:`~hshade.model.scene.Scene` (its ``width`` x ``height``, or
        ``size`` x ``size``: the whole frame in one viewport) and its
        ``subpixel_bits`` (0 if it has none); the defaults for ``None``."""
        if params is None:
            return cls()
        if isinstance(params, cls):
            return params
        size = getattr(params, "size", None)
        width, height = (getattr(params, "width", size), getattr(params, "height", size))
        if not all(_is_int(v) for v in (width, height)):
            raise TypeError(f"params must be a ShaderConfig or a Scene, not {params!r}")
        return cls(width=int(width), height=int(height),
                   subpixel_bits=int(getattr(params, "subpixel_bits", 0)))

    @property
    def build(self):
        """The :data:`BUILD_PARAMS` of this configuration, by name."""
        return {key: getattr(self, key) for key in BUILD_PARAMS}

    @property
    def raster(self):
        """The rasterizer's configuration: the tile, a tag of the Phong bit
        and the polygon number, the subpixel bits."""
        return RasterConfig(width=self.width, height=self.height, tag_width=1 + POLY_ID_WIDTH,
                            subpixel_bits=self.subpixel_bits)

    @property
    def screen(self):
        """The format of a triangle command's vertex positions."""
        return screen_format(self.subpixel_bits)

    @property
    def depth(self):
        return DepthConfig(width=self.width, height=self.height)

    @property
    def pixel_light(self):
        return LightConfig(normalize=self.normalize)

    @property
    def vertex_light(self):
        """The light unit of the vertex passes: the vertex stage's own, which
        does not normalize (vertex normals are unit length), or with one
        light unit the pixels' (``light_units=1``)."""
        return self.pixel_light if self.light_units == 1 else LightConfig()


def _is_int(value):
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)

