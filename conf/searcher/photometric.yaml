# Paper's 1D photometric search along the anchor ray (variant=authors: the released code's point-cloud search)
defaults:
  - photometric_schema
  - _self_
