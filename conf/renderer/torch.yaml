# Pure-PyTorch tile-based differentiable 3DGS rasterizer (plugin renderer_torch).
defaults:
  - torch_schema
  - _self_
