# Deterministic Hydra folders derived from the overrides, never from timestamps, so a rerun of a
# sweep lands in the same folders. Training runs themselves live in runs/train/<config hash>/.
run:
  dir: ${paths.runs_dir}/hydra/${sweep_name}/${topomask_dirname:${hydra.job.override_dirname}}
sweep:
  dir: ${paths.runs_dir}/hydra/${sweep_name}
  subdir: ${topomask_dirname:${hydra.job.override_dirname}}
job:
  chdir: false
  config:
    override_dirname:
      kv_sep: "="
      item_sep: ","
      exclude_keys: [sweeps, launcher, hydra/launcher, sweep_name, paths.runs_dir, paths.cache_dir]
callbacks:
  sweep_summary:
    _target_: topomask.harness.hydra_callbacks.SweepSummary
