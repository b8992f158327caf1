# The paper's 1D photometric search along the anchor ray (searcher=authors_reprojection: the released code's)
defaults:
  - photometric_schema
  - _self_
