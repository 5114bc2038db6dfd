"""Config defaults stated in prose, checked against the composed configs.

A claim is written "`KEY` defaults to VALUE" or "`KEY` (default VALUE)" (VALUE a number, true /
false / null, a word, or `code`); a KEY no config has is reported too (a renamed key leaves the
docs stale). The looser forms "`KEY` (NUMBER", "`KEY` = NUMBER" and "`KEY`, NUMBER" are claims too
when some config has KEY (they also match module paths and examples, which are no config key).
KEY is looked up in every stage's composed config (and `hev train`'s for each agent); the claim
holds when every config that has KEY has VALUE there.
"""

from __future__ import annotations

import dataclasses
import math
import re
from enum import Enum
from functools import cache
from pathlib import Path

from hevems_cli.configs import compose_typed

KEY = r"`(?P<key>[a-z_]\w*(?:\.\w+)+)`"
NUMBER = r"[-+]?\d[\d_]*(?:\.\d+)?(?:[eE][-+]?\d+)?(?![\w])(?!\.\d)"  # a full stop may follow
STRICT_RE = re.compile(KEY + r"\s*(?:defaults?\s+to|\(default:?)\s+(?P<value>`[^`]+`|" + NUMBER + r"|[A-Za-z_]\w*)")
LOOSE_RE = re.compile(KEY + r"\s*(?:\(|=\s*|,\s*)(?P<value>" + NUMBER + ")")
CONFIGS = (("simulate", ()), ("dp", ()), ("ingest", ()), ("eval", ()),
           ("train", ("agent=ddpg",)), ("train", ("agent=ddpg_expert",)), ("train", ("agent=dql",)))
MISSING = object()


@cache
def composed() -> tuple[tuple[str, object], ...]:
    return tuple((" ".join(["hev", stage, *over]), compose_typed(stage, list(over))) for stage, over in CONFIGS)


def lookup(cfg, key: str):
    node = cfg
    for part in key.split("."):
        if dataclasses.is_dataclass(node) and hasattr(node, part):
            node = getattr(node, part)
        elif isinstance(node, dict) and part in node:
            node = node[part]
        else:
            return MISSING
    return node


def same_value(stated: str, actual) -> bool:
    stated = stated.strip("`")
    if isinstance(actual, Enum):
        actual = actual.value
    if actual is None:
        return stated in ("null", "None")
    if isinstance(actual, bool):
        return stated.lower() == str(actual).lower()
    if isinstance(actual, int | float):
        try:
            return math.isclose(float(stated.replace("_", "")), float(actual), rel_tol=1e-12, abs_tol=0.0)
        except ValueError:
            return False
    return stated == str(actual)


def claims(text: str) -> list[tuple[int, str, str, bool]]:
    """(line, key, stated value, strict) of every claim in `text`, the strict forms first."""
    found = [(m, True) for m in STRICT_RE.finditer(text)] + [(m, False) for m in LOOSE_RE.finditer(text)]
    return [(text.count("\n", 0, m.start()) + 1, m["key"], m["value"], strict) for m, strict in found]


def check_text(text: str, where: str) -> list[str]:
    """One line per claim in `text` that the composed configs contradict."""
    problems = []
    for line, key, value, strict in claims(text):
        found = [(name, lookup(cfg, key)) for name, cfg in composed()]
        found = [(name, v) for name, v in found if v is not MISSING]
        if not found:
            if strict:
                problems.append(f"{where}:{line}: `{key}` is in no composed config (stated default {value})")
            continue
        wrong = [f"{v!r} in `{name} --cfg job`" for name, v in found if not same_value(value, v)]
        if wrong:
            problems.append(f"{where}:{line}: `{key}` stated default {value}, but {'; '.join(wrong)}")
    return problems


def check_files(paths: list[Path], root: Path) -> tuple[int, list[str]]:
    """(number of claims found, problems) over `paths`."""
    count, problems = 0, []
    for path in paths:
        text = path.read_text(encoding="utf-8")
        count += sum(1 for _line, key, _v, strict in claims(text)
                     if strict or any(lookup(cfg, key) is not MISSING for _n, cfg in composed()))
        problems += check_text(text, str(path.relative_to(root)))
    return count, problems
