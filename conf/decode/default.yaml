# Raster -> vector decoding of the mask head (topomask.raster), paper §3 and supplementary.
# Every key here is eval-time only: changing it never retrains, the eval task re-decodes the
# cached raw network outputs.
tau: 0.95              # mask probability threshold τ (Eq. rasterization); supp. threshold table
proposals: multiple    # none (baseline: coarse expectation) | single | multiple (every mask pixel)
use_offset: true       # apply the predicted 2D offsets (multiple-proposal ablation)
use_height: true       # apply the predicted heights
postprocess: p4_arc    # none | p2 | p3 | arc | p3_arc | p4_arc (polynomial order + arc-length resampling)
num_points: 11         # points per decoded centerline (OpenLane-V2 evaluation copy)
