# gsplat's CUDA rasterizer (optional extra: pip install -e '.[gsplat]'); without CUDA, gsplat's
# slow pure-PyTorch reference path (for checks). With pipeline.device=cuda for GPU runs.
defaults:
  - gsplat_schema
  - _self_
