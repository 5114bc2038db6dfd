"""`hydra/sweeper=optuna` (conf/hydra/sweeper/optuna.yaml): `hevems_pipelines.search.OptunaSearch`."""

from hevems_pipelines.search import OptunaSearch


class OptunaSweeper(OptunaSearch):
    """Hydra finds plugins by the module they are defined in: this class is that name."""
