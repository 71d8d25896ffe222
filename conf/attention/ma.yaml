# Mask2Former masked attention: previous layer's mask > 0.5, fully masked rows unmasked.
name: ma
