# Adam on a se(3) increment with the paper's Laplacian reliability mask (mask=none: full-image ablation)
defaults:
  - laplacian_schema
  - _self_
