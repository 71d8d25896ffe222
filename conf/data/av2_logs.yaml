# A folder of raw Argoverse 2 sensor logs; topomask.gt builds the OpenLane-V2-format ground truth
# (±50 m or ±100 m, any split) from their HD maps. Example: data=av2_logs data.root=/datasets/av2/sensor
name: av2_logs
source: av2
root: ???              # folder of AV2 log folders (each with map/, city_SE3_egovehicle.feather, ...)
cache_dir: ${paths.cache_dir}
representation: centerline
image_preprocess: paper         # topomask.model.bev.IMAGE_PREPROCESS key: tiny (synthetic 1/16-AV2 images) | paper | av2_tiny
#                                 (real AV2 images to the tiny model's 128 x 96 inputs)
zones: null            # Near-split zone file (Lilja et al. style), required for split=near on real logs
# training batch of one optimisation step over all processes (the paper's 8); each of the trainer.devices x
# trainer.num_nodes DDP processes loads global_batch_size / processes (it must divide)
global_batch_size: 8
# photometric (TopoNet's / TopoMLP's PhotoMetricDistortionMultiViewImage, training images only) | none
augment: photometric
num_workers: 6          # per rank; a SLURM task gets these + 2 CPUs (docs/cluster.md, "Memory and CPUs per node")
pin_memory: true
# where the BEV encoder's pooling tables are built: loader (each worker builds its samples' on the host: one rig per
# log would thrash the encoder's device cache) | model (the encoder builds and caches them); never hashed
pooling_tables: loader
