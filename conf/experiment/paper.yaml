# @package _global_
# The paper's method (LSGS-Loc, Sec. III and IV-A). Where the paper leaves a detail open, the released
# code's reading (github.com/xzhang-z/LSGS-Loc), marked "released:". Networks are the weight-free
# stand-ins of the defaults (relpose=opencv, retriever backbone dense_sift); the paper's are
# relpose=reloc3r and retriever/backbone=dinov2, which need their checkpoints (README, "Weights").
defaults:
  - override /searcher: photometric  # Sec. III-C (the default is searcher=pnp)
  - override /refiner/mask: laplacian  # Sec. III-D

experiment_name: paper
retriever:
  top_k: 3  # Sec. IV-A: the top-3 hits are candidates
  rerank_candidates: 0  # ranked by the global descriptor only
  db_augmentation: true  # one rendered view at the midpoint of consecutive database poses
pipeline:
  refine_check_chi2: .inf  # no check of the refined pose against Phase 2's correspondences
  refine_photos: 0  # Phase 3 compares the query with renders only
  phases: 3
  relpose_min_confidence: 0.0  # Eq. 1 always: R_q = dR R_ref
searcher:
  gamma_min: 0.2  # Sec. IV-A: [0.2 d_P, 2.0 d_P], Ns = 30, alpha 0.8, beta 0.2
  gamma_max: 2.0
  num_steps: 30
  alpha: 0.8
  beta: 0.2
  normalize: false  # Eq. min_search as written (no min-max normalisation of the two terms)
  min_alpha: 0.0  # L_k over the whole image
  search_long_side: 1600  # released: candidates compared at a long side of 1600 px (never upscaled)
refiner:
  reference_mask_share: 0.0  # no database photos in the mask
  adapt_map_iterations: 0  # the map as it is (no colours fitted to database photos)
  iterations: 200  # Sec. IV-A: Adam, lr 0.018, cosine annealing, capped at 200 iterations
  lr: 0.018
  cosine_annealing: true
  scheduler_t_max: 300  # released: the paper gives no period
  early_stopping: true  # "capped at": released: stop after 50 steps without a better loss
  patience: 50
  min_delta: 0.0
  pyramid_levels: 1  # one level, at the query's resolution
  level_split: []
  refine_scale: 1.0
  standardize_window: 0  # no neighbourhood standardisation (and with mask.standardize=false none at all)
  pose_parameters: increment  # Eq. rotation_update: R <- exp([phi]x) R, about the camera centre
  rotation_pivot: camera
  translation_scale: none  # translation in scene units (released: so does the released code)
  mask:  # Eqs. laplacian_score, binary_mask: mean |Laplacian| per patch >= tau, chosen at the first iteration
    tau_mode: absolute  # "a predefined threshold"
    # released: var(3x3 Laplacian) * 255^2 >= 0.02, i.e. a Laplacian std of sqrt(0.02) / 255; as a mean
    # |Laplacian| (Gaussian: std * sqrt(2 / pi)) that is 4.4e-4. On synthetic small renders it keeps every
    # patch, as the released test keeps every block (benchmarks/mask_threshold.py)
    tau: 4.4e-4
    min_alpha: 0.0  # every pixel of the image domain
    standardize: false  # Eq. photo_loss compares the images as they are
