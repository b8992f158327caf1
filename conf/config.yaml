# Top-level config of `lsgsfw localize`. Every group option extends a structured-config schema
# (registered by the framework or by the plugin that provides it), so unknown keys and wrong
# types fail at composition time.
defaults:
  - lsgsfw_base
  - dataset: synthetic_uav
  - renderer: torch
  - retriever: anyloc
  - relpose: opencv
  - searcher: pnp
  - refiner: laplacian
  - optional experiment: null
  - _self_

hydra:
  run:
    # deterministic, so that re-running the same command resumes in the same folder
    dir: outputs/${experiment_name}_${dataset.name}/${hydra.job.override_dirname}
  sweep:
    dir: multirun/${dataset.name}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
  job:
    name: lsgsfw  # the job's log file is lsgsfw.log (Hydra would name it after the module, cli)
    chdir: false
    config:
      override_dirname:
        kv_sep: "="
        item_sep: ","
        exclude_keys: [hydra.launcher, progress]
