# Structure-based Phase 2: RootSIFT matches query <-> render, lifted with the rendered depth, PnP + RANSAC
defaults:
  - pnp_schema
  - _self_
