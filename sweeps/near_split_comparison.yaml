# @package _global_
# Paper Table "near_split_remapped": the Near-split comparison with score remapping. Our TopoMaskV3
# (M) and (F) rows are measured; the peer rows are quoted from the paper (marked, never ranked).
#   python -m topomask.run sweeps=near_split_comparison
sweep_name: near_split_comparison
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      sensor: camera         # a camera-only table of the paper (the CPU recipe default is camera_lidar)
      split: near
report:
  name: near_split_comparison
  caption: Geographically disjoint split, V1.1 metric with score remapping
  paper_label: "table: near_split_remapped"
  rows: [output_type]
  columns: [metric]
  where: {output_type: [mask, fusion], topology: remapped, metric: [DET_l, DET_l_ch, TOP_ll, OLS_l]}
  order: {output_type: [mask, fusion], metric: [DET_l, DET_l_ch, TOP_ll, OLS_l]}
  labels: {output_type: Method, mask: TopoMaskV3 (M) (ours), fusion: TopoMaskV3 (F) (ours)}
  quoted:
    - {label: TopoNet, values: {DET_l: 18.9, DET_l_ch: 23.5, TOP_ll: 12.7, OLS_l: 26.0}}
    - {label: TopoMLP, values: {DET_l: 15.6, DET_l_ch: 22.4, TOP_ll: 14.5, OLS_l: 25.3}}
    - {label: TopoLogic, values: {DET_l: 16.9, DET_l_ch: 22.7, TOP_ll: 15.5, OLS_l: 26.3}}
    - {label: TopoMaskV2 (M), values: {DET_l: 16.4, DET_l_ch: 20.1, TOP_ll: 10.9, OLS_l: 23.2}}
    - {label: TopoMaskV2 (F), values: {DET_l: 18.5, DET_l_ch: 23.8, TOP_ll: 11.7, OLS_l: 25.5}}
    - {label: TopoBDA, values: {DET_l: 20.8, DET_l_ch: 24.9, TOP_ll: 13.0, OLS_l: 27.3}}
    - {label: TopoMaskV3 (M) (paper), values: {DET_l: 19.3, DET_l_ch: 25.6, TOP_ll: 13.6, OLS_l: 27.3}}
    - {label: TopoMaskV3 (F) (paper), values: {DET_l: 20.5, DET_l_ch: 26.2, TOP_ll: 15.1, OLS_l: 28.5}}
  notes: ["Quoted rows were trained on the real OpenLane-V2 Near split; measured rows on the data of this run."]
