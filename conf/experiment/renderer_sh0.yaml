# @package _global_
# Renderer swap: view-independent colour (SH degree 0) in every render of the pipeline.
experiment_name: renderer_sh0
renderer:
  sh_degree: 0
