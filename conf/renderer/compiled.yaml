# Tile-based differentiable 3DGS rasterizer compiled with numba (plugin renderer_compiled).
defaults:
  - compiled_schema
  - _self_
