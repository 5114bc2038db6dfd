"""Where the shipped configs and data live, and how user paths are resolved.

The repository keeps `conf/` and `data/` at its top level. A wheel carries them as package data
under `hevems_cli/_shipped/` (setup.py maps them there at build time). Both are found from the
location of the `hevems_cli` package that is running (importlib.resources), so the shipped files
always belong to the code that reads them:

- installed from a wheel: `<site-packages>/hevems_cli/_shipped/{conf,data}`;
- a source tree (editable install, or PYTHONPATH on a checkout): the checkout's `conf/` and
  `data/`, next to `hevems_cli/`.

Everything a stage writes goes under the working directory (or where the user points it), never
under SHIPPED_ROOT.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

SHIPPED_DIRS = ("conf", "data")


def _shipped_root() -> Path:
    """The folder that holds the shipped `conf/` and `data/` (see the module docstring)."""
    package = Path(str(files("hevems_cli"))).resolve()
    in_wheel = package / "_shipped"
    if (in_wheel / "conf").is_dir():
        return in_wheel
    return package.parent


SHIPPED_ROOT = _shipped_root()
CONF_DIR = SHIPPED_ROOT / "conf"
DATA_DIR = SHIPPED_ROOT / "data"
# the name of SHIPPED_ROOT before wheels carried the data (a checkout's root); same folder
REPO_ROOT = SHIPPED_ROOT


def resolve_input(path: str | Path) -> Path:
    """A user path: absolute, or relative to the working directory, else a shipped file.

    `data/...` and `conf/...` that do not exist under the working directory are the shipped ones,
    so that `hev` works from any directory once installed; anything else is returned as given
    (the caller reports it missing).
    """
    p = Path(path).expanduser()
    if p.is_absolute() or p.exists():
        return p
    if p.parts and p.parts[0] in SHIPPED_DIRS:
        shipped = SHIPPED_ROOT / p
        if shipped.exists():
            return shipped
    return p
