# A NeRF / instant-ngp / nerfstudio capture: `dataset=transforms_json dataset.root=DIR`
# (DIR/transforms.json, its images, DIR/map.ply in the frame of the transform matrices).
defaults:
  - transforms_json_schema
  - _self_
