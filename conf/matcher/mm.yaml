# Mask matcher: λ_cls C_cls + λ_BCE C_BCE + λ_Dice C_Dice on K random points (Mask2Former).
name: mm
cost_class: 2.0
cost_mask: 5.0
cost_dice: 5.0
