"""Triangle set-up, rasterizer and depth buffer: the screen, frame and tile
formats, :class:`RasterConfig` and :class:`DepthConfig`.

Triangles come in with screen vertices in fixed point (subpixel_bits
fractional bits, 0 for whole pixels); the rasterizer emits the pixels
whose centres (x + 0.5, y + 0.5) the top-left rule gives them, with
depth and three attributes interpolated at the centre. Edges are walked
exactly (an integer DDA with an error term, the Bresenham form), so shared
edges are watertight and the coverage is that of exact edge functions.
Depth and attributes use plane equations, a(x, y) = a0 + Gx (x - x0) +
Gy (y - y0), whose gradients N / area take the reciprocal of the area from
the log-space divider; they are accumulated modulo 2^interp.width (see
RasterConfig.interp). docs/raster.md has the derivations and ranges.
"""

from dataclasses import dataclass

from .fixed import SCREEN_DEPTH, Fixed, _check_int, signed_width, unsigned_width
from .arith import DividerConfig


__all__ = ["SCREEN", "FRAME_XY", "READOUT_XY", "TILE_XY", "ATTR", "MAX_SUBPIXEL_BITS", "screen_format",
           "tile_format", "largest_frame_side", "RASTER_ATTRS", "RASTER_CHANNELS", "RASTER_LANES", "RasterConfig",
           "DepthConfig", "MAX_VIEWPORT"]

#: The most fractional bits a vertex position may have
#: (:attr:`RasterConfig.subpixel_bits`); Direct3D 10 and later ask for 8.
MAX_SUBPIXEL_BITS = 8


def screen_format(subpixel_bits=0):
    """A vertex coordinate, -2048..2048 - 2^-subpixel_bits pixels (x grows
    right, y down), with ``subpixel_bits`` fractional bits."""
    return Fixed("screen", signed=True, int_bits=11, frac_bits=subpixel_bits)


def largest_frame_side(subpixel_bits=0):
    """The widest (and tallest) frame whose every pixel a triangle can
    cover with ``subpixel_bits`` fractional bits: column c's centre,
    (2c + 1) / 2 pixels, must lie strictly left of the largest vertex x
    (a centre on a right edge is not covered), and the frame is at most
    :data:`MAX_VIEWPORT`. 2047 with 0 or 1 bits (a vertex reaches 2047 or
    2047.5, not past pixel 2047's centre), 2048 with 2 or more."""
    screen = screen_format(subpixel_bits)
    last_column = ((2 * screen.raw_max - 1) // screen.one - 1) // 2
    return min(last_column + 1, MAX_VIEWPORT)


def tile_format(subpixel_bits=0):
    """A vertex coordinate in the set-up: the screen format less the tile's
    origin (:data:`FRAME_XY`, whole pixels), -4095..2048 pixels. Exact edge
    functions and the plane equations do not change under a translation by
    whole pixels, so a pixel's coverage and values are those of the whole
    frame whichever tile it is drawn in."""
    return Fixed("tile_xy", signed=True, int_bits=12, frac_bits=subpixel_bits)


#: A vertex coordinate in whole pixels (the format with no subpixel bits).
SCREEN = screen_format(0)
#: A pixel of the frame, 0..2047: the tile origin (the CLEAR command's) and
#: the coordinates of the module's fragments and read-out.
FRAME_XY = Fixed("frame_xy", signed=False, int_bits=11, frac_bits=0)
#: A read-out pixel's frame coordinates, 0..4094: the tile's origin
#: (FRAME_XY) plus the pixel's place in the buffers (0..MAX_VIEWPORT - 1).
#: An edge tile's pixels past the frame keep their coordinates, so none
#: wraps onto the frame's first columns or rows; the host drops them.
READOUT_XY = Fixed("readout_xy", signed=False, int_bits=12, frac_bits=0)
#: A set-up coordinate in whole pixels (:func:`tile_format` with no subpixel
#: bits): also the range of a pixel row or column before clipping.
TILE_XY = tile_format(0)
#: A generic vertex attribute, an integer: an RGB intensity 0..255
#: (Gouraud), a NORMAL component (Phong) or 0 (flat). Depth is SCREEN_DEPTH.
ATTR = Fixed("attr", signed=True, int_bits=15, frac_bits=0)
#: Attributes per vertex and interpolated channels (depth first).
RASTER_ATTRS = 3
RASTER_CHANNELS = 1 + RASTER_ATTRS
#: The set-up takes a triangle every RASTER_LANES cycles, one lane a cycle
#: through one divider and one set of multipliers: lane 2c + a computes
#: channel c's gradient along axis a (x, y); on the divider, lane 0 takes
#: the area's reciprocal, lanes 1..3 each edge's dx / dy, lanes 4..6 each
#: edge's start.
RASTER_LANES = 8


#: The largest viewport side, in pixels: a tile's buffers, or a whole frame
#: (whose pixels FRAME_XY numbers).
MAX_VIEWPORT = FRAME_XY.raw_max + 1


class _Viewport:
    """``width`` x ``height`` pixels, 1..MAX_VIEWPORT each, and the widths
    of a pixel's coordinates (shared by the rasterizer's and the depth
    unit's configurations)."""

    def _check_viewport(self):
        _check_int("width", self.width, 1, MAX_VIEWPORT)
        _check_int("height", self.height, 1, MAX_VIEWPORT)

    @property
    def x_width(self):
        return unsigned_width(self.width - 1)

    @property
    def y_width(self):
        return unsigned_width(self.height - 1)


@dataclass(frozen=True)
class RasterConfig(_Viewport):
    """The rasterizer's parameters (viewport, tag, interpolation precision)
    and every width derived from them.

    ``width`` x ``height``: the viewport, 1..2048 each; pixels outside it are
    never emitted. ``tag_width``: bits of the per-triangle tag copied to each
    of its fragments. ``attr_frac``: fractional bits of the interpolators.
    ``subpixel_bits``: fractional bits of the vertex positions, 0 (whole
    pixels) to :data:`MAX_SUBPIXEL_BITS`.
    ``table_size``, ``log_frac``, ``mant_frac``: the precision of the two
    log-space dividers of the set-up.
    """
    width: int = 64
    height: int = 64
    tag_width: int = 8
    attr_frac: int = 16
    #: 64-entry tables are logic; 128 or more go to block RAM, whose output
    #: delay feeds the divider's interpolation multiplier directly and
    #: limits the clock (docs/raster.md).
    table_size: int = 64
    log_frac: int = 16
    mant_frac: int = 18
    subpixel_bits: int = 0

    #: The area's magnitude is normalized to this many bits (leading one on
    #: top) before its reciprocal is taken.
    AREA_NORM_BITS = 20
    #: The reciprocal R ~ 2^(RECIP_SCALE + RECIP_QUOT_FRAC) / area_n:
    #: :attr:`recip_dividend` / area_n from the divider with
    #: RECIP_QUOT_FRAC fractional bits, held in RECIP_WIDTH bits (a quotient
    #: of 2^18 or more is halved).
    RECIP_SCALE = 23
    RECIP_QUOT_FRAC = 14
    RECIP_WIDTH = 18
    #: The dividend's offset below 2^23 per divider precision (table_size,
    #: log_frac, mant_frac), chosen among the offsets searched for the
    #: smallest largest |relative error| of R over every area: with 64-entry
    #: tables the error is otherwise mostly positive (docs/raster.md, "Set-up:
    #: depth and attributes"). A precision not listed divides 2^23 itself.
    RECIP_OFFSETS = {(64, 16, 18): 82}

    def __post_init__(self):
        self._check_viewport()
        _check_int("tag_width", self.tag_width, 1, 64)
        _check_int("attr_frac", self.attr_frac, 8, 16)
        _check_int("subpixel_bits", self.subpixel_bits, 0, MAX_SUBPIXEL_BITS)
        # the divider validates table_size, log_frac and mant_frac
        self.divider

    # -- fragment fields

    @property
    def row_width(self):
        """A row number or bound, 0..height."""
        return unsigned_width(self.height)

    @property
    def column_width(self):
        """A span bound, 0..width."""
        return unsigned_width(self.width)

    # -- vertex positions and edges

    @property
    def screen(self):
        """A vertex coordinate of the triangle stream."""
        return screen_format(self.subpixel_bits)

    @property
    def tile_xy(self):
        """A vertex coordinate in the set-up, in the tile's coordinates."""
        return tile_format(self.subpixel_bits)

    @property
    def subpixel_one(self):
        """One pixel in the units of a vertex coordinate, P = 2^subpixel_bits."""
        return 1 << self.subpixel_bits

    @property
    def centre_columns(self):
        """``(first, last)``: the x of the centres of columns 0 and
        width - 1 in vertex units, floored (P/2 and (2 width - 1) P / 2;
        0 and width - 1 with whole pixels, where x <= 0 and x > width - 1
        are the same tests). A triangle whose vertices are all at or left of
        the first, or all right of the last, has no centre inside nor on a
        left edge."""
        one = self.subpixel_one
        return one >> 1, ((2 * self.width - 1) * one) >> 1

    @property
    def span(self):
        """The largest |dx| or |dy| of an edge, in vertex units."""
        return self.screen.raw_max - self.screen.raw_min

    @property
    def skip_width(self):
        """Rows an edge skips above the viewport: fewer than its dy / P."""
        return unsigned_width(self.span >> self.subpixel_bits)

    @property
    def edge_term(self):
        """An edge's error term, its increment per row (dx mod dy) and its
        denominator (dy): 0..span, in units of 1 / dy pixel."""
        return Fixed("edge_term", signed=False, int_bits=unsigned_width(self.span), frac_bits=0)

    @property
    def edge_step(self):
        """An edge's whole pixels per row, floor(dx / dy): -4096..4095. An
        edge of more than one row has a dy above a pixel, so |dx / dy| <
        4096 at any subpixel precision; an edge of one row is never
        stepped within its triangle, and is given step 0."""
        return Fixed("edge_step", signed=True, int_bits=12, frac_bits=0)

    @property
    def edge_x(self):
        """An edge's pixel column: the first covered pixel of a left edge,
        the first uncovered one of a right edge, before clipping to the
        viewport, in the tile's coordinates: -4095..2048 on the edge's rows;
        the extra bits hold one step beyond them."""
        return Fixed("edge_x", signed=True, int_bits=13, frac_bits=0)

    # -- set-up arithmetic

    @property
    def delta_width(self):
        """A coordinate difference, -span..span."""
        return signed_width(-self.span, self.span)

    @property
    def area_width(self):
        """Twice the signed area, dx1 dy2 - dx2 dy1."""
        area_max = 2 * self.span * self.span
        return signed_width(-area_max, area_max)

    @property
    def channel_delta_width(self):
        """A difference of two channel values (depth or attribute)."""
        span = max(SCREEN_DEPTH.raw_max - SCREEN_DEPTH.raw_min, ATTR.raw_max - ATTR.raw_min)
        return signed_width(-span, span)

    @property
    def channel_width(self):
        """A channel value, signed: depth (unsigned 16) or an attribute."""
        return signed_width(min(SCREEN_DEPTH.raw_min, ATTR.raw_min),
                            max(SCREEN_DEPTH.raw_max, ATTR.raw_max))

    @property
    def numer_width(self):
        """A gradient's numerator, e.g. da1 dy2 - da2 dy1."""
        span = (1 << (self.channel_delta_width - 1)) - 1
        return signed_width(-2 * span * self.span, 2 * span * self.span)

    @property
    def recip_dividend(self):
        """The reciprocal's dividend, 2^23 less :attr:`RECIP_OFFSETS`' entry
        for this divider precision: with an offset, no area's reciprocal is
        exact, not even a power of two's."""
        offset = self.RECIP_OFFSETS.get((self.table_size, self.log_frac, self.mant_frac), 0)
        return (1 << self.RECIP_SCALE) - offset

    @property
    def start_factor_width(self):
        """A factor of a gradient in twice a channel's start value (the
        distance, doubled, in vertex units, from its anchor to the centre of
        column 0 or of the first visible row): P - x_lo - x_hi or
        (2 y_start + 1) P - y_lo - y_hi, signed, in the tile's coordinates,
        where a vertex lies in -4095 P..2048 P - 1. The y factor is below
        2P when y_start > 0 (the anchor's rows are then at or below the
        first), so both lie in P - 2 x_max..P - 2 x_min."""
        one = self.subpixel_one
        lowest = self.screen.raw_min - FRAME_XY.raw_max * one
        return signed_width(one - 2 * self.screen.raw_max, one - 2 * lowest)

    @property
    def edge_dividend_max(self):
        """The largest |m| of an edge's start, m = floor((T dx + (2 xf - P)
        dy - 1) / 2P): the first visible row's centre lies on the edge, T
        < 2 dy (doubled vertex units), and 0 <= xf < P, so |m| < dy |dx| / P
        + dy / 2 + 1 (docs/raster.md, "Set-up: edges")."""
        return self.span * self.span // self.subpixel_one + self.span // 2 + 1

    @property
    def divider(self):
        """The set-up's one divider, shared by the lanes: about 2^23 / area_n
        (the reciprocal, :attr:`recip_dividend`), |dx| / dy and |m| / dy (an
        edge's step and start, |m| up to :attr:`edge_dividend_max`: 2^24
        without subpixel bits), unsigned, 14 fractional bits (the signs are
        applied outside)."""
        a_width = max(unsigned_width(self.edge_dividend_max), self.RECIP_SCALE)
        return DividerConfig(a_width=a_width, b_width=self.AREA_NORM_BITS, a_signed=False,
                             quot_frac=self.RECIP_QUOT_FRAC, log_frac=self.log_frac,
                             table_size=self.table_size, mant_frac=self.mant_frac)

    @property
    def grad_shift_base(self):
        """Right shift of numerator * reciprocal to a gradient with
        ``attr_frac`` fractional bits, before the area's normalization shift
        sA (-20..area_width - 21) is added: 23 + 14 - attr_frac."""
        return self.RECIP_SCALE + self.RECIP_QUOT_FRAC - self.attr_frac

    @property
    def grad_shift_min(self):
        return self.grad_shift_base - self.AREA_NORM_BITS

    @property
    def grad_shift_max(self):
        return self.grad_shift_base + self.area_width - 1 - self.AREA_NORM_BITS

    @property
    def interp(self):
        """An interpolated value (and a gradient, per pixel), ``attr_frac``
        fractional bits. The set-up and the walker compute modulo
        2^interp.width: the true value at a covered pixel lies within the
        channel's range (the vertices' convex hull) plus the gradient error,
        so it is recovered exactly, while the extrapolated intermediates
        (the value at column 0, a gradient of a sliver) may wrap."""
        return Fixed("interp", signed=True, int_bits=self.channel_width, frac_bits=self.attr_frac)


@dataclass(frozen=True)
class DepthConfig(_Viewport):
    """The depth unit's buffers: ``width`` x ``height`` pixels (1..1024
    each), depth cleared to the farthest value, colour to ``clear_rgb``
    (0xRRGGBB), and a ``count_width``-bit counter of written fragments."""
    width: int = 64
    height: int = 64
    clear_rgb: int = 0
    count_width: int = 32

    def __post_init__(self):
        self._check_viewport()
        _check_int("clear_rgb", self.clear_rgb, 0, (1 << 24) - 1)
        _check_int("count_width", self.count_width, 1, 64)

    @property
    def size(self):
        return self.width * self.height

    @property
    def addr_width(self):
        return unsigned_width(self.size - 1)

    @property
    def clear_depth(self):
        """The farthest depth: with the strict less-than test, nothing at
        this depth is ever written after a clear."""
        return SCREEN_DEPTH.raw_max
