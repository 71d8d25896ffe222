# @package _global_
# Paper Table "split_wise_analysis": OLS_l of Bezier / Mask / Fusion on the five splits
# (camera only, ±50 m; five trainings).
#   python -m topomask.run sweeps=split_wise
# Same trainings as `python -m topomask.run -m sensor=camera split=original,near,farA,farB,farC`; not as
# `-m split=...` alone, which trains the CPU recipe's camera + LiDAR (the sensor is a training key, so other runs).
sweep_name: split_wise
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      sensor: camera         # a camera-only table of the paper (the CPU recipe default is camera_lidar)
      split: original,near,farA,farB,farC
report:
  name: split_wise
  caption: OLS_l generalisation across geographic splits (remapped TOP_ll)
  paper_label: "table: split_wise_analysis"
  fields: {split: split.name}
  rows: [output_type]
  columns: [split]
  where: {topology: remapped, metric: OLS_l}
  order: {output_type: [bezier, mask, fusion], split: [original, near, farA, farB, farC]}
  labels: {output_type: Output Type, bezier: Bezier, mask: Mask, fusion: Fusion, original: Original,
           near: Near, farA: FarA, farB: FarB, farC: FarC}
