# The long-range variant: x in [-100, 100] m, y in [-50, 50] m (ego frame).
name: r100
x_m: [-100.0, 100.0]
y_m: [-50.0, 50.0]
