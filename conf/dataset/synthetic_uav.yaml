# The built-in procedural UAV benchmark; `dataset.preset=tiny|small|large`.
defaults:
  - synthetic_uav_schema
  - _self_
