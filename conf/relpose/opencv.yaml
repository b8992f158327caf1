# Classical relative pose: SIFT, ratio test, essential matrix (USAC MAGSAC), recoverPose; no weights.
defaults:
  - opencv_schema
  - _self_
