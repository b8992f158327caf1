# Adam on the camera pose with a reliability mask: refiner/mask=laplacian (the paper's), none (full image,
# as rendered), alpha_valid (the map's pixels), authors_variance (the released code's); refiner.mask=NAME also works
defaults:
  - laplacian_schema
  - optional mask: laplacian
  - _self_
