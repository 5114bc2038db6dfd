"""One module per stage: `run(cfg, out_dir, run) -> summary`; `hevems_cli.stage` does the rest."""
