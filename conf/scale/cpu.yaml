# @package _global_
# The CPU scale of the paper's findings (reports/cpu/FINDINGS.md): any sweep file at the CPU recipe
# (conf/recipe/cpu.yaml; a sweep's own group choices, e.g. sensor=camera, still apply), with its runs, records and
# reports kept apart from paper scale: `scale` is a training key (its own hashes), runs go to <runs>/cpu and
# reports to reports/cpu. Seeds are swept on the command line:
#   python -m topomask.run sweeps=split_wise +scale=cpu seed=0,1,2
#   python -m topomask.report sweeps=split_wise +scale=cpu seed=0,1,2
defaults:
  - override /recipe: cpu
scale:
  name: cpu
paths:
  runs_dir: ${oc.env:TOPOMASK_RUNS,${paths.root}/runs}/cpu
  reports_dir: ${paths.root}/reports/cpu
