# Where things go. root = the folder `python -m topomask.run` is started in (like Hydra's outputs/).
root: ${topomask_cwd:}
runs_dir: ${oc.env:TOPOMASK_RUNS,${paths.root}/runs}      # training / eval jobs and their records
cache_dir: ${oc.env:TOPOMASK_CACHE,${paths.root}/.cache}  # synthetic worlds, GT, raw-output caches
reports_dir: ${paths.root}/reports                        # generated tables
