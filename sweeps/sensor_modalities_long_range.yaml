# @package _global_
# Paper Table "sensor_modalities_long_range": OLS_l of Bezier / Mask / Fusion over
# {original, near} x {camera, camera+LiDAR} x {±50 m, ±100 m} (eight trainings, three rows each).
#   python -m topomask.run sweeps=sensor_modalities_long_range
sweep_name: sensor_modalities_long_range
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      split: original,near
      sensor: camera,camera_lidar
      range: r50,r100
report:
  name: sensor_modalities_long_range
  caption: OLS_l per output type across splits, sensors and ranges (remapped TOP_ll)
  paper_label: "table: sensor_modalities_long_range"
  fields: {split: split.name, sensor: sensor.name, range: range.name}
  rows: [output_type]
  columns: [split, sensor, range]
  where: {topology: remapped, metric: OLS_l}
  order: {output_type: [bezier, mask, fusion], split: [original, near], sensor: [camera, camera_lidar],
          range: [r50, r100]}
  labels: {output_type: Output Type, bezier: Bezier, mask: Mask, fusion: Fusion, original: Original Split,
           near: Near Split, camera: Camera, camera_lidar: Cam+LiDAR, r50: "[-50,+50]", r100: "[-100,+100]"}
