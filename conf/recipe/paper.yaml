# @package _global_
# The paper's configuration (supplementary "Implementation Details") on one GPU: ResNet-50 BEV encoder,
# 200 queries, 10 decoder layers, camera only, bf16-mixed, 24 epochs (trainer=gpu) at a global batch of 8
# (data.global_batch_size). Real data: data=openlane_v2. The traffic-element branch (a separate ResNet-50 DAB-DETR)
# is on where the data ships traffic elements (te=auto: the OpenLane-V2 release; not Argoverse 2 logs).
defaults:
  - override /model: paper
  - override /bev: paper
  - override /sensor: camera
  - override /trainer: gpu
  - override /te: auto
# the traffic-element branch at the paper's size, its ResNet-50 from the same weights as the BEV encoder's
# (bev.weights: imagenet, or a local state_dict offline)
te:
  size: paper
  sizes: {paper: {backbone: {weights: '${bev.weights}'}}}
# checkpoints by time and at each epoch's end, not every 50 steps: one holds the weights and both AdamW moments of
# 96.7 M parameters (1.16 GB with TE on), and 24 epochs of Subset A are ~67k steps at batch 8 (docs/cluster.md,
# "Checkpoints")
checkpoint_every_n_steps: null
checkpoint_every_minutes: 30
callbacks:
  epoch_checkpoint:          # at each epoch's end: epoch_<n>.ckpt (the latest epoch's only) and last.ckpt
    _target_: lightning.pytorch.callbacks.ModelCheckpoint
    dirpath: null            # pinned by the task: the same folder and last.ckpt as model_checkpoint's
    filename: "epoch_{epoch:02d}"
    save_last: true          # Lightning writes last.ckpt at an epoch's end only beside a kept checkpoint
    enable_version_counter: false
    save_top_k: 1            # no monitor: the latest epoch's file, the one before it removed
    every_n_epochs: 1
    auto_insert_metric_name: false
