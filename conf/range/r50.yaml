# The standard OpenLane-V2 perception range: x in [-50, 50] m, y in [-25, 25] m (ego frame).
name: r50
x_m: [-50.0, 50.0]
y_m: [-25.0, 25.0]
