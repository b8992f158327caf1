# The built-in procedural UAV benchmark; `dataset.preset=tiny|small|large|survey_*`.
# `dataset.world=photo`: the same scenes ray-cast as photos, the map fitted with lsgsfw fit.
defaults:
  - synthetic_uav_schema
  - _self_
