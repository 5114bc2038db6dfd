# hydra/sweeper=optuna: hyper-parameter search with Optuna's TPE (pip install -e ".[search]";
# docs/train.md, "Hyper-parameter search"). The objective is the summary key `optimized_metric`;
# direction null: minimize for *cost*, maximize for *pct_of_dp* (hevems_cli/search.py). n_trials is
# the study's total (the same command again continues it); n_jobs trials run at once on the launcher.
# storage null: optuna.db next to the MLflow store.
_target_: hydra_plugins.hev_optuna_sweeper.optuna_sweeper.OptunaSweeper
n_trials: 20
n_jobs: 2
direction: null
storage: null
study_name: null
seed: 0
n_startup_trials: 5
params: {}
