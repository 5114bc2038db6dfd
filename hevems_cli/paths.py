"""Where the project's own files live, and how user paths are resolved."""

from __future__ import annotations

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
CONF_DIR = REPO_ROOT / "conf"
DATA_DIR = REPO_ROOT / "data"


def resolve_input(path: str | Path) -> Path:
    """A user path: absolute, or relative to the working directory, else to the repository.

    Outputs always go under the working directory; inputs fall back to the shipped data so that
    `hev` works from any directory once installed.
    """
    p = Path(path).expanduser()
    if p.is_absolute() or p.exists():
        return p
    shipped = REPO_ROOT / p
    return shipped if shipped.exists() else p
