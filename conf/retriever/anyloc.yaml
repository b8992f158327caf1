# AnyLoc retrieval: dense RootSIFT (default, no weights) or DINOv2 features -> VLAD -> cosine top-k
defaults:
  - anyloc_schema
  - _self_
