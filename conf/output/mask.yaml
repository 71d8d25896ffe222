# Mask-head output only: for models trained without the Bezier head.
types: [mask]
