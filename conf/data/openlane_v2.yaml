# The official OpenLane-V2 Subset-A release (info JSONs or collected pickles) at `root`.
# Example: data=openlane_v2 data.root=/datasets/OpenLane-V2
name: openlane_v2
source: openlane_v2
root: ???              # folder holding data_dict_subset_A_*.pkl or the info JSON tree
# folder of the TopoMaskV3 authors' split JSONs, data_dict_subset_A_<near|farA|farB|farC>.json: split=<name> re-splits
# the release with its file (split.release_file=/path overrides it for one split); null: only split=original
split_dir: null
cache_dir: ${paths.cache_dir}
representation: centerline
image_preprocess: paper         # topomask.model.bev.IMAGE_PREPROCESS key: tiny (synthetic 1/16-AV2 images) | paper | av2_tiny
#                                 (real AV2 images to the tiny model's 128 x 96 inputs)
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
