# TopoMaskV3 decoder + training, paper preset (supplementary "Implementation Details"):
# 200 queries, hidden 256, 6 encoder / 10 decoder layers over BEV scales 1, 1/2, 1/4; AdamW 3e-4,
# wd 1e-2, backbone/BEV lr x0.1, poly 0.9 with 1000 warm-up iterations; batch 8 (data.batch_size),
# gradient clip 35 (trainer.gradient_clip_val). Keys: topomask.lit.factory.
name: paper
decoder:
  hidden_dim: 256
  mask_dim: 256
  num_queries: 200
  encoder_layers: 6
  decoder_layers: 10
  n_heads: 8
  encoder_points: 4
  encoder_ffn_dim: 1024     # Mask2Former pixel decoder
  decoder_ffn_dim: 2048     # Mask2Former transformer decoder
  topology_dim: 128         # TopoNet relationship head
  num_control_points: 4
loss:
  num_points: 12544         # Mask2Former TRAIN_NUM_POINTS
  oversample_ratio: 3.0
  importance_ratio: 0.75
  no_object_weight: 0.1
  weights: {cls: 2.0, mask: 5.0, dice: 5.0, bezier: 5.0, offset: 20.0, height: 50.0, topology: 5.0}
optim:
  lr: 3.0e-4
  weight_decay: 1.0e-2
  encoder_lr_mult: 0.1
  warmup_steps: 1000
  warmup_ratio: 0.3333333333
  poly_power: 0.9
predict_top_k: 100          # raw outputs keep the 100 most confident queries per frame
targets:                    # raster targets: the paper's 4 px mask width and 4 px M_fg band at 0.5 m cells
  mask_px: 4
  band_px: 4.0
