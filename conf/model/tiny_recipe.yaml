# TopoMaskV3 decoder + training of the tiny recipe (recipe=tiny): the paper's layout at CPU size (one optimisation
# step at batch 2 takes about a second on 2 cores with bev=resnet18). Keys: topomask.lit.factory.
name: tiny  # hashed into the training hash: kept from when this file was model=tiny
decoder:
  hidden_dim: 32
  mask_dim: 32
  num_queries: 20
  encoder_layers: 1
  decoder_layers: 3
  n_heads: 4
  encoder_points: 4
  encoder_ffn_dim: 64
  decoder_ffn_dim: 64
  topology_dim: 16
  num_control_points: 4
loss:
  num_points: 1024          # K sampled points for mask matching and mask losses
  oversample_ratio: 3.0
  importance_ratio: 0.75
  no_object_weight: 0.1
  weights: {cls: 2.0, mask: 5.0, dice: 5.0, bezier: 5.0, offset: 20.0, height: 50.0, topology: 5.0}
optim:
  lr: 1.0e-3                # tiny runs are a few hundred steps; the paper's 3e-4 is in model=paper
  weight_decay: 1.0e-2
  encoder_lr_mult: 0.1
  warmup_steps: 10          # the paper's 1000 warm-up iterations scaled to a 300-step run
  warmup_ratio: 0.3333333333
  poly_power: 0.9
predict_top_k: null         # raw outputs keep every query
targets:                    # raster targets (topomask.raster.build_targets): the paper's 4 px mask and band
  mask_px: 4
  band_px: 4.0
