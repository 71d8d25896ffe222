"""BEV raster representation: grid, training targets and the mask-to-centerline decoder."""

from topomask.raster.bezier import bezier_sample, fit_bezier
from topomask.raster.decode import decode_masks, decode_with_options
from topomask.raster.decode_options import DecodeOptions
from topomask.raster.direction import QuadDirection, quad_direction_labels
from topomask.raster.fusion import fuse
from topomask.raster.grid import BevGrid
from topomask.raster.normalize import denormalize_bezier, denormalize_height, normalize_bezier, normalize_height
from topomask.raster.targets import FrameTargets, build_targets

__all__ = [
    "BevGrid",
    "DecodeOptions",
    "FrameTargets",
    "QuadDirection",
    "bezier_sample",
    "build_targets",
    "decode_masks",
    "decode_with_options",
    "denormalize_bezier",
    "denormalize_height",
    "fit_bezier",
    "fuse",
    "normalize_bezier",
    "normalize_height",
    "quad_direction_labels",
]
