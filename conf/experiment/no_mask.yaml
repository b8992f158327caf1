# @package _global_
# Laplacian-mask ablation: refinement on the full image, as rendered (the paper's baseline): no mask of
# any kind, so no database photos either (they would drop pixels through refiner.reference_mask_share).
defaults:
  - override /refiner/mask: none

experiment_name: no_mask
pipeline:
  refine_photos: 0
refiner:
  reference_mask_share: 0.0
  adapt_map_iterations: 0  # the map as it is
