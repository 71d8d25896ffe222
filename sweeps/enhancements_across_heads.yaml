# @package _global_
# Supplementary Table "architectural_enhancements_on_different_output_types": the enhancement
# trainings re-pivoted by output type (same runs as sweeps=mask_head_enhancements, shared by hash).
#   python -m topomask.run sweeps=enhancements_across_heads
sweep_name: enhancements_across_heads
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      sensor: camera         # a camera-only table of the paper (the CPU recipe default is camera_lidar)
      experiment: enh_aux_bezier,enh_ml1m,enh_bda
report:
  name: enhancements_across_heads
  caption: Enhancements across head types (OLS_l, remapped TOP_ll)
  paper_label: "sup_table: architectural_enhancements_on_different_output_types"
  fields: {enhancement: "choice:experiment"}
  rows: [enhancement]
  columns: [output_type]
  where: {topology: remapped, metric: OLS_l}
  order: {enhancement: [enh_aux_bezier, enh_ml1m, enh_bda], output_type: [bezier, mask, fusion]}
  labels: {enhancement: Enhancement, enh_aux_bezier: Base, enh_ml1m: + ML1M (from MM), enh_bda: + BDA (from MA),
           bezier: Bezier, mask: Mask, fusion: Fusion}
