# Top-level config of `lsgsfw localize`. Every group option extends a structured-config schema
# (registered by the framework or by the plugin that provides it), so unknown keys and wrong
# types fail at composition time.
defaults:
  - lsgsfw_base
  - dataset: synthetic_uav
  - renderer: compiled  # numba kernels, compiled once on first use; renderer=torch is the eager-PyTorch twin
  - retriever: anyloc
  - relpose: opencv
  - searcher: pnp
  - refiner: laplacian
  - optional experiment: null
  - _self_

hydra:
  run:
    # deterministic, so that re-running the same command resumes in the same folder; the name is
    # Hydra's override_dirname with path values shortened to their last part and a hash (lsgsfw/run_names.py)
    dir: outputs/${experiment_name}_${dataset.name}/${lsgsfw_run_name:${hydra.overrides.task},${hydra.job.config.override_dirname.exclude_keys}}
  sweep:
    dir: multirun/${dataset.name}
    subdir: ${hydra.job.num}_${lsgsfw_run_name:${hydra.overrides.task},${hydra.job.config.override_dirname.exclude_keys}}
  job:
    name: lsgsfw  # the job's log file is lsgsfw.log (Hydra would name it after the module, cli)
    chdir: false
    config:
      override_dirname:
        kv_sep: "="
        item_sep: ","
        exclude_keys: [hydra.launcher, progress]
