# @package _global_
# The paper's settings (LSGS-Loc, Sec. IV-A): top-3 retrieval with DB augmentation, the 1D
# photometric search (gamma 0.2 .. 2.0, Ns = 30, alpha 0.8, beta 0.2), 200 Adam iterations
# (lr 0.018, cosine annealing) with the Laplacian mask.
defaults:
  - override /searcher: photometric  # the paper's Phase 2 (the default is searcher=pnp)

experiment_name: paper
retriever:
  top_k: 3
  rerank_candidates: 0  # the paper ranks by the global descriptor only
  db_augmentation: true
searcher:
  variant: paper
  gamma_min: 0.2
  gamma_max: 2.0
  num_steps: 30
  alpha: 0.8
  beta: 0.2
refiner:
  iterations: 200
  level_split: []  # split evenly over the pyramid levels
  rotation_pivot: camera  # R <- exp([phi]x) R about the camera centre
  lr: 0.018
  cosine_annealing: true
  early_stopping: false  # the paper runs all 200 iterations
  mask: laplacian
pipeline:
  phases: 3
