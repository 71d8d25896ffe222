"""TopoMaskV3 network modules: the BEV encoder lives in :mod:`topomask.model.bev`."""
