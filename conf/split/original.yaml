# Original: the OpenLane-V2 split (real data) or a log-level random split (synthetic world).
# Geographic overlap between train and val: in-distribution performance.
name: original
release_file: null     # optional TopoMaskV3 authors' split JSON (data_dict format), by path
