# @package _global_
# The authors' released code (see DESIGN.md, "Where the authors' released code differs"):
# top-1 retrieval without rendered database views, point-cloud reprojection search with the
# sliding-window vote, Adam lr 1.8e-3 with patience 50, the 10x10 variance mask with the 50 % rule.
defaults:
  - override /searcher: photometric  # the paper's Phase 2 (the default is searcher=pnp)

experiment_name: authors_code
retriever:
  top_k: 1
  rerank_candidates: 0
  db_augmentation: false
searcher:
  variant: authors
refiner:
  iterations: 200
  level_split: []  # split evenly over the pyramid levels
  rotation_pivot: camera
  lr: 0.0018
  mask: authors_variance
  early_stopping: true
  patience: 50
