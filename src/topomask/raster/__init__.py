"""BEV raster representation: grid, training targets and the mask-to-centerline decoder."""

from topomask.raster.bezier import bezier_sample, fit_bezier
from topomask.raster.direction import QuadDirection, quad_direction_labels
from topomask.raster.grid import BevGrid
from topomask.raster.normalize import denormalize_bezier, denormalize_height, normalize_bezier, normalize_height
from topomask.raster.targets import FrameTargets, build_targets

__all__ = [
    "BevGrid",
    "FrameTargets",
    "QuadDirection",
    "bezier_sample",
    "build_targets",
    "denormalize_bezier",
    "denormalize_height",
    "fit_bezier",
    "normalize_bezier",
    "normalize_height",
    "quad_direction_labels",
]
