# @package _global_
# The authors' released code (github.com/xzhang-z/LSGS-Loc; docs/design.md, "The authors' released code
# reads some steps differently"); the file each setting comes from is named beside it. Networks are
# the weight-free stand-ins of the defaults (the released code: Reloc3r-224, DINOv2 ViT-G/14 VLAD).
defaults:
  - override /searcher: authors_reprojection  # src/models/pose_distance_search.py
  - override /refiner/mask: authors_variance  # src/utils/loss.py: 10x10 blocks, re-selected every step until dropped

experiment_name: authors_code
retriever:  # scripts/run_workflow.py: keep_top1_only, no rendered database views
  top_k: 1
  rerank_candidates: 0
  db_augmentation: false
renderer:
  antialiased: true  # scripts/run_workflow.py: gsplat rasterize_mode="antialiased"
searcher:
  search_long_side: 1600  # scripts/run_workflow.py: the search runs at a long side of 1600 px
pipeline:
  refine_check_chi2: .inf  # no check of the refined pose against Phase 2's correspondences
  refine_photos: 0  # Phase 3 compares the query with renders only
  phases: 3
  relpose_min_confidence: 0.0  # src/models/pose_distance_search.py: Reloc3r's rotation is always applied
refiner:  # src/models/pose_render_optimizer.py, scripts/run_workflow.py defaults
  reference_mask_share: 0.0
  adapt_map_iterations: 0  # the map as it is
  iterations: 200
  lr: 0.0018  # learning_rate 1e-3 x 1.8 for both parameter groups
  cosine_annealing: true
  scheduler_t_max: 300  # whatever the iteration count
  early_stopping: true  # patience 50 on the best loss
  patience: 50
  min_delta: 0.0
  pyramid_levels: 1  # render_opt_image_size "original": one level at the query's resolution
  level_split: []
  refine_scale: 1.0
  standardize_window: 0  # src/utils/loss.py compares the images as they are
  pose_parameters: absolute  # so(3) log of the world-from-camera rotation and the camera centre, scene units
