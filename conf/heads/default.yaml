# Prediction-head switches (class and mask heads are always on).
# Ablations: heads.offset / heads.height (multiple-proposal table), heads.bezier (aux Bezier head;
# required by attention=bda, matcher=ml1m and the bezier / fusion output types).
offset: true
height: true
bezier: true
