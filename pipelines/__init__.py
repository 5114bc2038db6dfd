"""The stage layer: one module per stage with `run(cfg, out_dir, run) -> summary`; `runner` (Hydra,
MLflow run, summary.json, exit codes) calls them. Only `hevems_cli.cli` imports this package."""
