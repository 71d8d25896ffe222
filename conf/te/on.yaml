# Traffic-element branch on (docs/traffic-elements.md, "The traffic-element branch (`te=on`)"): a DAB-DETR
# detector with DN-DETR denoising queries on the front camera, with its own backbone, and the TopoNet-style lane-TE
# topology head; the losses L_t (DAB-DETR) and L_lt (TopoNet) join the lane losses as
# L_total = L_l + L_t + L_ll + L_lt. Keys: topomask.lit.factory.te_branch_from_config.
enabled: true
# detector size: tiny (CPU runs, the overfit test) | paper (ResNet50, DAB-DETR's 256 / 6 / 6 / 8 / 2048,
# TopoNet's 100 traffic-element queries); `te.size=paper` selects it
size: tiny
sizes:
  tiny:
    backbone: {depth: small, channels: [16, 32, 64], weights: null}   # stride 16 on the 128 px tiny front image
    hidden_dim: 32
    num_queries: 20
    encoder_layers: 1
    decoder_layers: 3
    n_heads: 4
    ffn_dim: 64
    topology_dim: 16
  paper:
    backbone: {depth: resnet50, channels: [], weights: imagenet}       # the paper: a separate ResNet50
    hidden_dim: 256
    num_queries: 100
    encoder_layers: 6
    decoder_layers: 6
    n_heads: 8
    ffn_dim: 2048
    topology_dim: 128
# learning-rate multiplier of the TE backbone, relative to the branch's rate (as the lane branch's PV backbone: 0.1)
backbone_lr_mult: 0.1
# the detector's learning rate relative to the lane model's base rate (model.optim.lr; the lane-TE topology head
# stays at the base rate, as the lane-lane one); the paper trains everything at one rate
lr_mult: 1.0
# DN-DETR denoising queries (training only): DN-DETR's 5 groups, label noise 0.2, box noise 0.4
dn: {enabled: true, groups: 5, label_noise: 0.2, box_noise: 0.4}
# DAB-DETR's Hungarian matching costs: focal class 2, L1 5, GIoU 2
matcher: {cost_class: 2.0, cost_bbox: 5.0, cost_giou: 2.0}
# λ: DAB-DETR's focal 1, L1 5, GIoU 2 (L_t); TopoNet's topology weight 5 (L_lt)
loss:
  weights: {cls: 1.0, l1: 5.0, giou: 2.0, lcte: 5.0}
# TE queries kept per frame in raw outputs and predictions (null = all)
predict_top_k: null
