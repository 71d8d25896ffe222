"""The experiment harness behind ``python -m topomask.run`` and ``python -m topomask.report``.

Modules (one job each):
    resolvers       OmegaConf resolvers and the project's config / sweep folders.
    validate        fail-fast config validation, before any work starts.
    hashing         training-run and eval-run hashes of the resolved config.
    records         ``final_metrics.json`` (the done marker) and the running / failed markers.
    jobs            deterministic job folders and job states (done / running / failed / missing).
    lightning_setup Trainer, callbacks and loggers from the config (pinned checkpoint folder).
    raw_cache       cached raw per-query network outputs of a trained run.
    tasks           the train / eval / prepare tasks.
    sweeps          expansion of a sweep file into its cells.
    tables          table specs (``report:`` in each sweep file) and records -> tidy frames.
    render          CSV / booktabs LaTeX / Markdown / bar-chart output of a table.
    hydra_callbacks the end-of-multirun summary.
"""
