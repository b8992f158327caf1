# Top-level config of `lsgsfw fit`: the same dataset and renderer groups as `lsgsfw localize`.
# The fit trains on the dataset's database views and scores the map at the query poses.
defaults:
  - lsgsfw_fit_base
  - dataset: synthetic_uav
  - renderer: compiled  # 1.8x faster than torch for the same map (README, "Fit a map")
  - _self_

dataset:
  map_required: false  # fitting makes the map

hydra:
  run:
    dir: outputs/fit_${dataset.name}/${lsgsfw_run_name:${hydra.overrides.task},${hydra.job.config.override_dirname.exclude_keys}}
  sweep:
    dir: multirun/fit_${dataset.name}
    subdir: ${hydra.job.num}_${lsgsfw_run_name:${hydra.overrides.task},${hydra.job.config.override_dirname.exclude_keys}}
  job:
    name: lsgsfw_fit
    chdir: false
    config:
      override_dirname:
        kv_sep: "="
        item_sep: ","
        exclude_keys: [hydra.launcher, progress]
