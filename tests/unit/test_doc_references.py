"""Every repository path and every module name the prose names exists: a move or a rename that leaves
a stale `hevems_cli/...` path, `tests/test_x.py` or `hevems_cli.x.y` in a doc, a comment, a docstring
or a config file fails here, listing each place.

Scanned: README.md, BENCHMARKS.md, docs/, data/**/README.md, conf/, Makefile, .ci/run, pyproject.toml,
setup.py, MANIFEST.in, and the .py files of hevems_cli/, pipelines/, hevems_dev/ and tests/. A path
token starts with a top-level folder (`hevems_cli/`, `pipelines/`, `hevems_pipelines/` = pipelines/,
`hevems_dev/`, `tests/`, `conf/`, `data/`, `docs/`, `tools/`); a module name with `hevems_cli.`,
`hevems_pipelines.` or `hevems_dev.` (its module found by importlib, the rest attributes of it).
A component in capitals (NAME, STAGE) or `x` is a placeholder, not a name.
"""

from __future__ import annotations

import importlib
import importlib.util
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
FOLDERS = ("hevems_cli", "pipelines", "hevems_pipelines", "hevems_dev", "tests", "conf", "data", "docs", "tools")
PATH_RE = re.compile(r"(?<![\w/.])((?:" + "|".join(FOLDERS) + r")/[\w./*{},-]*[\w*}])")
MODULE_RE = re.compile(r"(?<![\w/.])((?:hevems_cli|hevems_pipelines|hevems_dev)(?:\.[A-Za-z_]\w*)+)")
# named on purpose: the wheel-only location of conf/ and data/, the SAC example of docs/ARCHITECTURE.md
# ("adding an algorithm"), a profile a test expects to be missing, "hevems_cli/ or pipelines/" in a
# message, and the generator's old module that the shipped samples' workbook title keeps (their bytes)
KNOWN_ABSENT = ("hevems_cli/_shipped", "hevems_cli._shipped", "conf/agent/sac.yaml", "hevems_cli/agents/sac.py",
                "conf/reproduce/nope.yaml", "hevems_cli/pipelines")
KNOWN_ABSENT_IN = {"hevems_cli/ingest/synthetic.py": ("hevems_cli.ingest.generate",)}


def scanned_files() -> list[Path]:
    files = [REPO / n for n in ("README.md", "BENCHMARKS.md", "Makefile", ".ci/run", "pyproject.toml", "setup.py",
                                "MANIFEST.in")]
    files += sorted((REPO / "docs").glob("*.md")) + sorted((REPO / "data").rglob("README.md"))
    files += sorted((REPO / "conf").rglob("*.yaml"))
    for folder in ("hevems_cli", "pipelines", "hevems_dev", "tests"):
        files += sorted(p for p in (REPO / folder).rglob("*.py") if "__pycache__" not in p.parts)
    return [p for p in files if p.exists() and p != Path(__file__).resolve()]


def _placeholder(parts: list[str]) -> bool:
    return any(re.fullmatch(r"[A-Z][A-Z0-9_]*|x", part) for part in parts)


def path_exists(token: str) -> bool:
    token = token.rstrip(".,:;)")
    if token.startswith(KNOWN_ABSENT) or _placeholder(re.split(r"[/.]", token)):
        return True
    if token.startswith("hevems_pipelines/"):
        token = "pipelines/" + token.removeprefix("hevems_pipelines/")
    stem = re.split(r"[*{]", token)[0]
    return (REPO / token).exists() if stem == token else any(REPO.glob(stem + "*"))


def module_resolves(name: str) -> bool:
    """`name` is a module, or a module followed by attributes of it."""
    parts = name.split(".")
    if name.startswith(KNOWN_ABSENT) or _placeholder(parts[1:]):
        return True
    for k in range(len(parts), 0, -1):
        module = ".".join(parts[:k])
        try:
            if importlib.util.find_spec(module) is None:
                continue
        except ModuleNotFoundError:
            continue
        obj = importlib.import_module(module)
        return all((obj := getattr(obj, attr, None)) is not None for attr in parts[k:])
    return False


def stale_references() -> list[str]:
    found = []
    for path in scanned_files():
        where = path.relative_to(REPO).as_posix()
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            found += [f"{where}:{number}: path {m.group(1)}" for m in PATH_RE.finditer(line)
                      if not path_exists(m.group(1))]
            found += [f"{where}:{number}: module {m.group(1)}" for m in MODULE_RE.finditer(line)
                      if m.group(1) not in KNOWN_ABSENT_IN.get(where, ()) and not module_resolves(m.group(1))]
    return found


def test_every_named_path_and_module_exists():
    stale = stale_references()
    assert not stale, "stale references (moved or renamed?):\n" + "\n".join(stale)


def test_the_check_sees_a_stale_path_and_a_stale_module():
    assert not path_exists("tools/make_can10hz_samples.py") and path_exists("hevems_dev/samples.py")
    assert path_exists("hevems_pipelines/demo.py") and path_exists("conf/agent/NAME.yaml")
    assert not module_resolves("hevems_cli.agents.ddpg_expert") and module_resolves("hevems_cli.agents.td3.TD3")
    assert not module_resolves("hevems_pipelines.ingest.ingest_direct")
    assert module_resolves("hevems_cli.ingest.batch.ingest_direct")
