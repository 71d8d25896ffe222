# @package _global_
# Paper Table "dataset_splits" with the measured overlap statistic: the share of val keyframes
# within 5 m of a train keyframe (Lilja et al.), per split, from the prepare task's records.
#   python -m topomask.run sweeps=dataset_splits
sweep_name: dataset_splits
task: prepare
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      split: original,near,farA,farB,farC
report:
  name: dataset_splits
  caption: Dataset splits with the measured geographic overlap (val keyframes within 5 m of train, %)
  paper_label: "tab: dataset_splits"
  fields: {split: split.name}
  rows: [split]
  columns: [metric]
  where: {metric: [overlap_5m, n_train, n_val]}
  order: {split: [original, near, farA, farB, farC], metric: [overlap_5m, n_train, n_val]}
  scale: {n_train: 1.0, n_val: 1.0}
  decimals: {n_train: 0, n_val: 0}
  labels: {split: Dataset Split, original: Original, near: Near, farA: FarA, farB: FarB, farC: FarC,
           overlap_5m: Geo. Overlap (%), n_train: Train keyframes, n_val: Val keyframes}
  highlight: {best: null, second: null}
