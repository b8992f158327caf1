# @package _global_
# Renderer swap: the antialiased (Mip-Splatting-style compensated) 0.3 px low-pass.
experiment_name: renderer_antialiased
renderer:
  antialiased: true
