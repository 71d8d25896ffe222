# Traffic-element branch off (the default): lane-only TopoMaskV3, as on Argoverse 2 logs, which have no traffic
# elements. Adds nothing to the training hash (topomask.harness.hashing): a lane-only run is the same run, with
# the same record, as before the branch existed.
enabled: false
