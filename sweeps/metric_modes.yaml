# @package _global_
# Supplementary Table "near_split_remapped_comparison": the flawed V1.1 TOP_ll versus the remapped
# one on the Near split, plus our fixed metric as a third column (topomask's extension). Eval-time
# only: all three modes are scored from one decoding. Peer rows quoted from the paper (no fixed column).
#   python -m topomask.run sweeps=metric_modes
sweep_name: metric_modes
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      sensor: camera         # a camera-only table of the paper (the CPU recipe default is camera_lidar)
      split: near
report:
  name: metric_modes
  caption: Flawed (V1.1) vs remapped vs fixed TOP_ll
  paper_label: "table: near_split_remapped_comparison"
  rows: [output_type]
  columns: [topology, metric]
  where: {output_type: [mask, fusion], metric: [TOP_ll, OLS_l]}
  order: {output_type: [mask, fusion], topology: [v1.1, remapped, fixed], metric: [TOP_ll, OLS_l]}
  labels: {output_type: Method, mask: TopoMaskV3 (M) (ours), fusion: TopoMaskV3 (F) (ours),
           v1.1: Flawed Metric, remapped: Remapped Metric, fixed: Fixed Metric (ours)}
  highlight: {best: null, second: null}
  quoted:
    - {label: TopoNet, values: {v1.1/TOP_ll: 6.2, v1.1/OLS_l: 22.4, remapped/TOP_ll: 12.7, remapped/OLS_l: 26.0}}
    - {label: TopoMLP, values: {v1.1/TOP_ll: 13.0, v1.1/OLS_l: 24.7, remapped/TOP_ll: 14.5, remapped/OLS_l: 25.3}}
    - {label: TopoLogic, values: {v1.1/TOP_ll: 15.0, v1.1/OLS_l: 26.1, remapped/TOP_ll: 15.5, remapped/OLS_l: 26.3}}
    - {label: TopoMaskV2 (M), values: {v1.1/TOP_ll: 6.1, v1.1/OLS_l: 20.4, remapped/TOP_ll: 10.9, remapped/OLS_l: 23.2}}
    - {label: TopoMaskV2 (F), values: {v1.1/TOP_ll: 6.6, v1.1/OLS_l: 22.6, remapped/TOP_ll: 11.7, remapped/OLS_l: 25.5}}
    - {label: TopoBDA, values: {v1.1/TOP_ll: 10.6, v1.1/OLS_l: 26.1, remapped/TOP_ll: 13.0, remapped/OLS_l: 27.3}}
    - {label: TopoMaskV3 (M) (paper), values: {v1.1/TOP_ll: 5.8, v1.1/OLS_l: 23.0, remapped/TOP_ll: 13.6,
                                              remapped/OLS_l: 27.3}}
    - {label: TopoMaskV3 (F) (paper), values: {v1.1/TOP_ll: 6.6, v1.1/OLS_l: 24.2, remapped/TOP_ll: 15.1,
                                              remapped/OLS_l: 28.5}}
