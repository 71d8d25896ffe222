"""Traffic-element (TE) branch of TopoMaskV3: DAB-DETR with DN-DETR denoising on the front camera, and the
TopoNet-style lane-TE topology head (supplementary "Architecture Overview": distinct, non-weight-sharing
backbones for the TE and centerline branches; the TE branch after DAB-DETR with DN-DETR / DINO concepts)."""

from topomask.model.te.branch import TeBranch, TeLossWeights
from topomask.model.te.image import TeImageTransform, boxes_from_pixels, boxes_to_pixels
from topomask.model.te.targets import TeTargets

__all__ = ["TeBranch", "TeImageTransform", "TeLossWeights", "TeTargets", "boxes_from_pixels", "boxes_to_pixels"]
