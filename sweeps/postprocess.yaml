# @package _global_
# Supplementary Table "postprocess_analysis": curve reconstruction of the mask-head point outputs.
# Eval-time only (one training, six re-decodings of its cached raw outputs).
#   python -m topomask.run sweeps=postprocess
sweep_name: postprocess
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      sensor: camera         # a camera-only table of the paper (the CPU recipe default is camera_lidar)
      decode.postprocess: none,p2,p3,arc,p3_arc,p4_arc
report:
  name: postprocess
  caption: Post-processing of the mask-head point outputs (remapped TOP_ll)
  paper_label: "table:postprocess_analysis"
  fields: {postprocess: decode.postprocess}
  rows: [postprocess]
  columns: [metric]
  where: {output_type: mask, topology: remapped, metric: [DET_l, DET_l_ch, TOP_ll, OLS_l]}
  order: {postprocess: [none, p2, p3, arc, p3_arc, p4_arc], metric: [DET_l, DET_l_ch, TOP_ll, OLS_l]}
  labels: {postprocess: Method, none: None, p2: P2, p3: P3, arc: Arc, p3_arc: P3+Arc, p4_arc: P4+Arc}
