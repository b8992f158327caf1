# @package _global_
# Phase-ablation row "Phase 1+2": retrieval, relative rotation and photometric search, no refinement.
experiment_name: phase12
pipeline:
  phases: 2
