"""The end of a cross-validated eval sweep (`hev eval -m study=kfold3`, docs/study.md): a Hydra
callback in the launching process, so it is the same on every launcher. It reads each job's
`fold_trips.csv` under the sweep dir (a folder every job writes to, as Hydra's launchers assume)
and writes `study.md`, `study.csv`, `study_trips.csv` and `study.png` beside them."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from hevems_cli.evaluation import study
from hevems_cli.io import atomic_write
from hevems_pipelines.fold_eval import FOLD_TRIPS


def write_report(sweep_dir: Path) -> Path | None:
    """The study report of the fold evaluations under `sweep_dir` (None: there are none)."""
    files = sorted(Path(sweep_dir).glob(f"*/{FOLD_TRIPS}"))
    if not files:
        return None
    trips = pd.concat([pd.read_csv(f) for f in files], ignore_index=True)
    table = study.aggregate(trips)
    atomic_write(sweep_dir / "study_trips.csv", lambda q: trips.to_csv(q, index=False))
    atomic_write(sweep_dir / "study.csv", lambda q: table.to_csv(q, index=False))
    md = study.markdown(table)
    folds = sorted(trips["fold"].unique())
    text = (f"# Cross-validated study: {len(folds)} folds ({', '.join(map(str, folds))}), "
            f"{trips['trip'].nunique()} held-out trips\n\n{md}\n![runs](study.png)\n")
    atomic_write(sweep_dir / "study.md", lambda q: Path(q).write_text(text))
    study.figure(trips, sweep_dir / "study.png")
    print(md, end="")
    print(f"hev eval: study report {sweep_dir / 'study.md'}")
    return sweep_dir / "study.md"


class StudyReport(Callback):
    def on_multirun_end(self, config: DictConfig, **kwargs) -> None:
        write_report(Path(config.hydra.sweep.dir))
