# @package _global_
# Paper Table "mask_head_enhancements": cumulative mask-head enhancements on split=original
# (four trainings: conf/experiment/enh_*.yaml).
#   python -m topomask.run sweeps=mask_head_enhancements
sweep_name: mask_head_enhancements
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      sensor: camera         # a camera-only table of the paper (the CPU recipe default is camera_lidar)
      experiment: enh_base,enh_aux_bezier,enh_ml1m,enh_bda
report:
  name: mask_head_enhancements
  caption: Mask-head enhancements (mask head, remapped TOP_ll)
  paper_label: "table: mask_head_enhancements"
  fields: {method: "choice:experiment"}
  rows: [method]
  columns: [metric]
  where: {output_type: mask, topology: remapped, metric: [DET_l, DET_l_ch, TOP_ll, OLS_l]}
  order: {method: [enh_base, enh_aux_bezier, enh_ml1m, enh_bda], metric: [DET_l, DET_l_ch, TOP_ll, OLS_l]}
  labels: {method: Method, enh_base: Base Mask Head, enh_aux_bezier: + Auxiliary Bezier Regression,
           enh_ml1m: + ML1M (from MM), enh_bda: + BDA (from MA)}
