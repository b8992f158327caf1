# @package _global_
# Laplacian-mask ablation: refinement on the full image, as rendered (the paper's baseline).
defaults:
  - override /refiner/mask: none

experiment_name: no_mask
