# AnyLoc retrieval: retriever/backbone=dense_sift (default, no weights) or dinov2 features -> VLAD -> cosine top-k
defaults:
  - anyloc_schema
  - optional backbone: dense_sift
  - _self_
