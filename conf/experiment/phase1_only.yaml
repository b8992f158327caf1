# @package _global_
# Phase-ablation row "Phase 1": the retrieved database pose is the estimate.
experiment_name: phase1_only
pipeline:
  phases: 1
