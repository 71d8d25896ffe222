# TopoMaskV3 decoder + training, CPU recipe: the tiny preset's layout, retuned to learn per
# CPU-minute on a 2-core machine from a randomly initialised backbone. What differs from model=tiny_recipe and why
# (measured in docs/model.md, "CPU recipe"):
# * 40 queries: the tiny preset's 20 are fewer than the GT lanes of 17-26% of the default world's frames.
# * encoder_lr_mult 1.0: the paper's x0.1 protects an ImageNet-pretrained backbone; here the backbone starts
#   from random weights (no download on these machines) and must learn at the full rate.
# * offset / height weights 2 / 5 (paper 20 / 50): at 1 m cells the offset L1 in pixels dominated the summed
#   loss (about 46 of 240 per layer) and slowed the mask and class terms shared through the BEV features;
#   with 2 / 5 the offset error falls as fast and the class / Dice / Bezier terms fall faster.
# * targets 2 px mask and 2 px band: the paper's 4 px at 0.5 m cells are 2 m; at the tiny grid's 1 m cells
#   4 px would be a 4 m wide mask, wider than a lane, so neighbouring lanes' masks overlapped.
# * lr 2e-3 (tiny 1e-3) with 50 warm-up steps (tiny 10): the Dice, class and Bezier terms fall faster over
#   the first 300 steps (Dice 4.00 vs 4.15 at step 300) with no instability.
defaults:
  - tiny_recipe
  - _self_
name: cpu   # hashed into the training hash: kept from when this file was model=cpu
decoder:
  num_queries: 40
loss:
  weights: {cls: 2.0, mask: 5.0, dice: 5.0, bezier: 5.0, offset: 2.0, height: 5.0, topology: 5.0}
optim:
  lr: 2.0e-3
  encoder_lr_mult: 1.0
  warmup_steps: 50
targets:
  mask_px: 2
  band_px: 2.0
