# Primary config of `python -m topomask.run` (train / eval / prepare tasks).
#
# Axes are config groups; select one option per group (`split=near`), sweep with `-m split=near,farA`
# or run a whole paper table with `sweeps=<table>` (files in the top-level `sweeps/` folder).
# Groups marked `optional` belong to other parts of topomask (decoder/training: model, attention,
# matcher, heads; BEV encoder: sensor, bev); the harness validates that the selected options exist
# before any work starts (topomask.harness.validate).
# The choices below are what a bare run uses: the CPU recipe's (conf/recipe/cpu.yaml, last in the list, selects the
# same sensor / bev / model / trainer); recipe=tiny | recipe=paper replace them (recipe=paper te too), and any group
# can still be chosen on its own (`sensor=camera`).
defaults:
  - _self_
  - data: synthetic
  - split: original
  - range: r50
  - optional sensor: camera_lidar
  - optional bev: resnet18
  - optional model: cpu_recipe
  - optional attention: bda
  - optional matcher: ml1m
  - optional heads: default
  # traffic-element branch (DAB-DETR on the front camera + lane-TE topology): off | on (conf/te)
  - te: "off"
  - output: all
  # the architecture preset over attention / matcher / heads / output: topomaskv3 (selects nothing) | topobda
  - arch: topomaskv3
  - decode: default
  - topology: all
  - trainer: cpu_recipe
  - logger: csv
  - callbacks: default
  - paths: default
  - extras: default
  - launcher: basic
  - hydra: default
  - optional sweeps: null
  - experiment: null
  # the CPU recipe by default; recipe=tiny | recipe=paper select the others
  - recipe: cpu

# train: fit, then evaluate every output type in every topology mode (writes final_metrics.json).
# eval: re-decode / re-score a trained run from its cached raw network outputs, never retraining.
# prepare: build (or reuse) the dataset and its ground truth, record the split statistics.
# predict: write OpenLane-V2 submissions of a trained run (the one the training keys hash to, or eval_run) for
#   one part of the data, `predict.split` (test: frames without annotation), one file per output type, at
#   <train run>/submissions/<split>-<output>.pkl; never a record, never retraining.
# pretrain: only the synthetic pre-training run a bev.weights=synthetic job starts from (trained, or skipped when
#   its record exists), e.g. once before a parallel sweep of such jobs.
task: train

# Name of the sweep (paper table) a job belongs to; sweep files set it. Only used for the Hydra
# log folder: training runs are shared between sweeps through their config hash.
sweep_name: single

seed: 0

# Training-relevant top-level keys: their resolved values form the training-run hash
# (topomask.harness.hashing). Two tables that need the same training share one run.
hashing:
  # `arch` options are @package _global_ presets: they add no `arch` node and enter the hash through the
  # attention / matcher / heads they select (arch=topobda equals those choices made by hand, one run);
  # listed so that a key an arch option ever sets under `arch.` is hashed too
  # `scale` (conf/scale, +scale=cpu) keeps a scale's runs apart; absent keys are not hashed, so adding one to this
  # list changes no existing hash
  # `te` is hashed only when te.enabled is true, so te=off leaves every lane-only hash as it was
  train_keys: [data, split, range, sensor, bev, model, arch, attention, matcher, heads, te, trainer, seed, pipeline, scale]
  # pipeline builders that define what is trained (decoder / evaluator are eval-time)
  pipeline_keys: [fingerprint, prepare, datamodule, module]
  # trainer keys that change where/how fast a run executes, not what it learns
  trainer_exclude: [accelerator, devices, num_nodes, strategy, enable_progress_bar,
                    log_every_n_steps, enable_model_summary, default_root_dir, sync_batchnorm]
  # data keys that locate or cache the data without changing it
  data_exclude: [root, cache_dir, num_workers, pin_memory, pooling_tables]

# Periodic checkpoints into <job>/checkpoints/last.ckpt (pinned dirpath), so a killed job resumes from its last
# save: every n optimisation steps (the CPU default), or, with checkpoint_every_n_steps: null, every
# checkpoint_every_minutes of training (recipe=paper: 30 min plus each epoch's end, since its checkpoint is ~1.2 GB;
# docs/cluster.md). Only one of the two may be set. SIGTERM, Ctrl-C and exceptions still save on the spot
# (callbacks.on_exception). Neither is a training key: the cadence changes no result.
checkpoint_every_n_steps: 50
checkpoint_every_minutes: null

# Builders the tasks call, each a `_target_` taking the resolved cfg (interface in
# topomask.harness.pipeline). Defaults: topomask's own stack; tests point them at small real models.
pipeline:
  # config groups the model builders read (owned by the decoder/training and BEV parts); validated
  # to exist before any work starts
  requires: [sensor, bev, model, attention, matcher, heads]
  fingerprint: {_target_: topomask.harness.stack.fingerprint, _partial_: true}
  prepare: {_target_: topomask.harness.stack.prepare, _partial_: true}
  datamodule: {_target_: topomask.harness.stack.datamodule, _partial_: true}
  module: {_target_: topomask.harness.stack.module, _partial_: true}
  decoder: {_target_: topomask.harness.stack.decode, _partial_: true}
  ground_truth: {_target_: topomask.harness.stack.ground_truth, _partial_: true}
  evaluator: {_target_: topomask.harness.stack.evaluate, _partial_: true, range_name: '${range.name}'}
  # optional: reference predictions on the same val frames (remove it to score no baselines)
  baselines: {_target_: topomask.harness.stack.baselines, _partial_: true}
  # task=predict: the DataModule and frame keys of one part of the data (predict.split)
  predict_data: {_target_: topomask.harness.stack.predict_datamodule, _partial_: true}

# Baselines scored beside every learned output type in every eval record (topomask.baselines):
# metrics["empty" | "constant" | "retrieval"][mode][metric]. Not part of the eval hash: they depend on
# the data only, and a record that lacks one gets it added when its eval job is rerun (no decoding).
baselines:
  types: [empty, constant, retrieval]
  # constant: the training GT lane set that scores best (DET_l, then OLS_l in `topology` mode) as the
  # prediction of `scored_frames` training keyframes, out of `candidates` (both evenly spaced, from
  # alternate training logs); searched once per dataset, cached under <gt dir>/baselines/
  constant: {candidates: 64, scored_frames: 128, topology: v1.1}
  # retrieval: nearest same-city training keyframe by ego position (+ heading_weight_m metres per radian)
  retrieval: {heading_weight_m: 0.0}

# task=predict: the part of the data to predict (train | val | test); on data=openlane_v2 the release's own part
# (test: the public test split, no annotation), on built data (synthetic, av2_logs) the part of `split`
predict:
  split: test

# Meta fields of every submission file (task=predict), written under the devkit's check_results key names
# (method, e2e, team, authors, e-mail, institution / company, country / region); `method` gets the output type
# appended, e.g. "TopoMaskV3 (mask)". Not part of any hash.
submission:
  method: TopoMaskV3
  team: ""
  authors: []
  e_mail: ""
  institution: ""
  country: ""   # ISO 3166 name or code, as the devkit's check_results expects
  e2e: true

# eval task: which trained run to re-evaluate. null = the run that this config's training keys
# hash to (so `task=eval decode.tau=0.5` re-scores the default training); or a run directory.
eval_run: null

# bev.weights=synthetic: the start made by a synthetic pre-training (topomask.harness.pretrain). This node, merged
# over the job's own config, is the pre-training job's: a training run with its own record and hash (made by the
# first job that asks for it, reused by the rest), whose hash enters the hash of every job that starts from it.
# Not part of any other hash.
pretrain:
  data:
    world: {first_city: 6}     # cities GLN .. LRS: no city, road network, drive or lane id of the AVN .. FRN world
  split: {name: original, release_file: null}
  seed: 0
  bev: {weights: null}
  trainer: {max_steps: 1500}   # the CPU recipe's schedule

# the raw-output cache (topomask.harness.raw_cache) keeps each query's mask, offset and height only at the pixels
# whose mask probability is at least min_prob: an eval at a lower decode.tau computes the cache again
raw_cache:
  min_prob: 0.01      # the supplementary's threshold table starts at tau = 0.01

hydra:
  # The top-level `sweeps/` folder becomes the `sweeps` config group (one file per paper table).
  # hydra.searchpath is honoured only in the primary config (Hydra docs, advanced/search_path).
  searchpath:
    - file://${topomask_root:}
