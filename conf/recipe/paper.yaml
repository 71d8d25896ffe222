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
