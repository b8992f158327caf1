# @package _global_
# Laplacian-mask ablation: refinement on the full image.
experiment_name: no_mask
refiner:
  mask: none
