# The released code's search: optical-axis candidates scored by a reprojected point cloud of the reference depth
defaults:
  - authors_reprojection_schema
  - _self_
