# @package _global_
# The main job (`python -m topomask.run`, the CPU recipe on the default synthetic world) over seeds 0, 1 and 2:
# its held-out v1.1 scores as mean ± std over the seeds, next to the baselines on the same frames. One seed is not a
# result: the training is chaotic enough that a change in summation order moves mask DET_l by a factor of two.
# Not a table of the paper. The trainings are the main job's own (`sweeps` is not a training key), so
#   python -m topomask.run sweeps=main_job      (same trainings as: python -m topomask.run -m seed=0,1,2)
#   python -m topomask.report sweeps=main_job --baselines
sweep_name: main_job
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      seed: 0,1,2
report:
  name: main_job
  caption: The main job over seeds 0-2 (CPU recipe, held-out val, v1.1), mean ± std
  rows: [output_type]
  columns: [metric]
  where: {topology: v1.1, metric: [DET_l, DET_l_ch, TOP_ll, OLS_l, IoU_lane]}
  order: {output_type: [mask, fusion, bezier], metric: [DET_l, DET_l_ch, TOP_ll, OLS_l, IoU_lane]}
  labels: {output_type: Output, mask: Mask, fusion: Fusion, bezier: Bezier}
  highlight: {best: null, second: null}
  baselines: [empty, constant, retrieval]
