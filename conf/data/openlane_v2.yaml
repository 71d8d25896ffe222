# The official OpenLane-V2 Subset-A release (info JSONs or collected pickles) at `root`.
# Example: data=openlane_v2 data.root=/datasets/OpenLane-V2
name: openlane_v2
source: openlane_v2
root: ???              # folder holding data_dict_subset_A_*.pkl or the info JSON tree
cache_dir: ${paths.cache_dir}
representation: centerline
image_preprocess: paper         # topomask.model.bev.IMAGE_PREPROCESS key: tiny (synthetic 1/16-AV2 images) | paper
batch_size: 8
num_workers: 8
pin_memory: true
