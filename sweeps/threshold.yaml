# @package _global_
# Supplementary Table "threshold_analysis": mask probability threshold τ of the point selection.
# Eval-time only (one training, eleven re-decodings of its cached raw outputs).
#   python -m topomask.run sweeps=threshold
sweep_name: threshold
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      sensor: camera         # a camera-only table of the paper (the CPU recipe default is camera_lidar)
      decode.tau: 0.01,0.1,0.2,0.3,0.4,0.5,0.6,0.7,0.8,0.9,0.95
report:
  name: threshold
  caption: Mask probability threshold (mask head, remapped TOP_ll)
  paper_label: "table:threshold_analysis"
  fields: {tau: decode.tau}
  rows: [tau]
  columns: [metric]
  where: {output_type: mask, topology: remapped, metric: [DET_l, DET_l_ch, TOP_ll, OLS_l]}
  order: {metric: [DET_l, DET_l_ch, TOP_ll, OLS_l]}
  labels: {tau: Threshold}
