# Bezier-head output only (e.g. the supplementary centerline vs lane-divider comparison).
types: [bezier]
