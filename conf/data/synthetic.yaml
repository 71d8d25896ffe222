# The embedded synthetic world (topomask.synth), written as Argoverse 2 sensor logs, turned into
# OpenLane-V2 frames by topomask.gt. Built on first use, reused afterwards (cache keyed by config).
name: synthetic
source: synth
preset: default        # topomask.synth preset: tiny | default
world_seed: 0
root: null             # null = ${paths.cache_dir}/synth (keyed by the world's config hash)
cache_dir: ${paths.cache_dir}
representation: centerline   # centerline | lane_divider (supplementary comparison)
image_preprocess: tiny          # topomask.model.bev.IMAGE_PREPROCESS key: tiny (synthetic 1/16-AV2 images) | paper | av2_tiny
#                                 (real AV2 images to the tiny model's 128 x 96 inputs)
# training batch of one optimisation step over all processes (2 on CPU; the paper's 8); each of the trainer.devices x
# trainer.num_nodes DDP processes loads global_batch_size / processes (it must divide)
global_batch_size: 2
# photometric (TopoNet's / TopoMLP's PhotoMetricDistortionMultiViewImage, training images only) | none
augment: photometric
num_workers: 0
pin_memory: false
