"""The reproduce profiles: conf/reproduce.yaml (every key, the full profile's values) merged with
conf/reproduce/NAME.yaml and `KEY=VALUE` overrides (OmegaConf dot-list)."""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from hevems_cli.errors import HevError
from hevems_cli.paths import CONF_DIR


def profile_names(conf_dir: Path = CONF_DIR) -> list[str]:
    return sorted(p.stem for p in (conf_dir / "reproduce").glob("*.yaml"))


def load_profile(name: str, overrides: list[str] | None = None, conf_dir: Path = CONF_DIR) -> DictConfig:
    """The profile `name` with `overrides`; an unknown name or key is one line naming it and the options."""
    path = conf_dir / "reproduce" / f"{name}.yaml"
    if not path.exists():
        raise HevError(f"profile '{name}': no conf/reproduce/{name}.yaml (options: {', '.join(profile_names(conf_dir))})")
    base = OmegaConf.load(conf_dir / "reproduce.yaml")
    OmegaConf.set_struct(base, True)
    try:
        cfg = OmegaConf.merge(base, OmegaConf.load(path), OmegaConf.from_dotlist(list(overrides or [])))
    except Exception as exc:  # omegaconf's ConfigKeyError / ValidationError: one line
        msg = str(exc).splitlines()[0]
        raise HevError(f"profile '{name}' ({path.name}): {msg}") from exc
    return cfg


def multi_trip_split(split: str, conf_dir: Path = CONF_DIR) -> tuple[list[str], list[str]] | None:
    """(training trips, held-out trips) of conf/split/SPLIT.yaml (`train`, `held_out`); None when the
    file is absent (the multi-trip part is then skipped, and the plan says so)."""
    path = conf_dir / "split" / f"{split}.yaml"
    if not path.exists():
        return None
    raw = OmegaConf.to_container(OmegaConf.load(path), resolve=False)
    train, held = raw.get("train") or [], raw.get("held_out") or []
    if not train or not held:
        raise HevError(f"conf/split/{split}.yaml: needs the lists train and held_out; "
                       f"found {len(train)} training and {len(held)} held-out trips")
    return [str(x) for x in train], [str(x) for x in held]
