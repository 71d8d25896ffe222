"""Lightning glue of TopoMaskV3: the LightningModule, the DataModule, optimisation and checkpoints."""
