# @package _global_
# Supplementary Table "sota_camera_only_subsetA" (S7): TopoMaskV3 against the state of the art on the Original
# split (geographically overlapping) in the full V1.1 OpenLane-V2 Score, traffic elements included. Our (M) and
# (F) rows are measured with the traffic-element branch on (te=on) and the unmodified V1.1 topology metric (the
# paper reports this table without score remapping); the peer rows and the paper's own are quoted (marked †,
# never ranked).
#   python -m topomask.run sweeps=original_sota
sweep_name: original_sota
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      sensor: camera         # a camera-only table of the paper (the CPU recipe default is camera_lidar)
      split: original
      te: "on"               # quoted: YAML reads a bare on as true
report:
  name: original_sota
  caption: Geographically overlapping split, V1.1 metric with traffic elements (OLS)
  paper_label: "tab: sota_camera_only_subsetA"
  rows: [output_type]
  columns: [metric]
  where: {output_type: [mask, fusion], topology: v1.1, metric: [DET_l, DET_t, TOP_ll, TOP_lt, OLS]}
  order: {output_type: [mask, fusion], metric: [DET_l, DET_t, TOP_ll, TOP_lt, OLS]}
  labels: {output_type: Method, mask: TopoMaskV3 (M) (ours), fusion: TopoMaskV3 (F) (ours)}
  quoted:
    - {label: STSU, values: {DET_l: 12.7, DET_t: 43.0, TOP_ll: 2.9, TOP_lt: 19.8, OLS: 29.3}}
    - {label: VectorMapNet, values: {DET_l: 11.1, DET_t: 41.7, TOP_ll: 2.7, TOP_lt: 9.2, OLS: 24.9}}
    - {label: MapTR, values: {DET_l: 8.3, DET_t: 43.5, TOP_ll: 2.3, TOP_lt: 8.3, OLS: 24.2}}
    - {label: TopoNet, values: {DET_l: 28.6, DET_t: 48.6, TOP_ll: 10.9, TOP_lt: 23.9, OLS: 39.8}}
    - {label: TopoMLP, values: {DET_l: 28.5, DET_t: 49.5, TOP_ll: 21.7, TOP_lt: 26.9, OLS: 44.1}}
    - {label: Topo2D, values: {DET_l: 29.1, DET_t: 50.6, TOP_ll: 22.3, TOP_lt: 26.2, OLS: 44.4}}
    - {label: TopoLogic, values: {DET_l: 29.9, DET_t: 47.2, TOP_ll: 23.9, TOP_lt: 25.4, OLS: 44.1}}
    - {label: RoadPainter, values: {DET_l: 30.7, DET_t: 47.7, TOP_ll: 22.8, TOP_lt: 27.2, OLS: 44.6}}
    - {label: TopoFormer, values: {DET_l: 34.7, DET_t: 48.2, TOP_ll: 24.1, TOP_lt: 29.5, OLS: 46.3}}
    - {label: TopoMaskV2 (M), values: {DET_l: 29.6, DET_t: 53.8, TOP_ll: 20.6, TOP_lt: 31.9, OLS: 46.3}}
    - {label: TopoMaskV2 (F), values: {DET_l: 34.5, DET_t: 53.8, TOP_ll: 24.5, TOP_lt: 35.6, OLS: 49.4}}
    - {label: TopoBDA, values: {DET_l: 38.9, DET_t: 54.3, TOP_ll: 27.6, TOP_lt: 37.3, OLS: 51.7}}
    - {label: TopoMaskV3 (M) (paper), values: {DET_l: 34.7, DET_t: 53.4, TOP_ll: 23.8, TOP_lt: 35.4, OLS: 49.1}}
    - {label: TopoMaskV3 (F) (paper), values: {DET_l: 35.5, DET_t: 53.4, TOP_ll: 25.9, TOP_lt: 36.7, OLS: 50.1}}
  notes: ["Quoted rows were trained on the real OpenLane-V2 Subset-A (Original split); measured rows on the data of
      this run.", "(M): mask-based, (F): fusion-based output."]
