# TopoBDA Bezier deformable attention: one head group per control point, `points` samples each.
# Needs the Bezier head (heads.bezier=true).
name: bda
points: 4
