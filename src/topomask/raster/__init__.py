"""BEV raster representation: grid, training targets and the mask-to-centerline decoder."""

from topomask.raster.grid import BevGrid

__all__ = ["BevGrid"]
