"""topomask: TopoMaskV3 (CVPR 2026) and its geographically fair road-topology benchmark.

Subpackages:
    metrics   OpenLane-V2 evaluator (DET_l, DET_l_ch, TOP_ll in three modes, OLS_l, DET_t, TOP_lt, OLS).
    av2       Argoverse 2 sensor-log reader (pyarrow / json, no ``av2`` dependency).
    synth     Embedded synthetic world written as Argoverse 2 sensor logs.
    gt        OpenLane-V2 ground truth from AV2 HD maps, lane dividers, geographic splits.
    raster    BEV grid, mask / offset / height targets and the mask-to-centerline decoder.
    model     BEV encoder, TopoMaskV3 decoder, heads, matcher and criterion.
    lit       Lightning module and data module.
"""

__version__ = "0.1.0"
