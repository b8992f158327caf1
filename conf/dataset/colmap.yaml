# An external dataset: `dataset=colmap dataset.root=DIR` (DIR/images, DIR/sparse[/0], DIR/map.ply).
defaults:
  - colmap_schema
  - _self_
