# Mask-L1 mix matcher: the mask matcher plus λ_reg times the Bezier control-point L1 cost.
# Needs the Bezier head (heads.bezier=true).
name: ml1m
cost_class: 2.0
cost_mask: 5.0
cost_dice: 5.0
cost_reg: 5.0
