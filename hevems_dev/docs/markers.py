"""The generated blocks of a Markdown file: `<!-- hev-docs:begin NAME -->` ... `<!-- hev-docs:end NAME -->`."""

from __future__ import annotations

import re
from pathlib import Path

from hevems_cli.errors import HevError

# a marker is a line of its own (a marker quoted inside a sentence is prose)
BLOCK_RE = re.compile(r"^<!-- hev-docs:begin (?P<name>[a-z0-9][a-z0-9-]*) -->\n(?P<body>.*?)"
                      r"^<!-- hev-docs:end (?P=name) -->$", re.S | re.M)
BEGIN_RE = re.compile(r"^<!-- hev-docs:begin (?P<name>[^ ]+) -->$", re.M)


def begin(name: str) -> str:
    return f"<!-- hev-docs:begin {name} -->"


def end(name: str) -> str:
    return f"<!-- hev-docs:end {name} -->"


def read_blocks(text: str, where: str = "") -> dict[str, str]:
    """NAME -> the body between its markers (without them). A begin marker without its end, or a
    name used twice, is an error naming the file."""
    blocks: dict[str, str] = {}
    for m in BLOCK_RE.finditer(text):
        if m["name"] in blocks:
            raise HevError(f"{where}: block {m['name']!r} appears twice")
        blocks[m["name"]] = m["body"]
    for m in BEGIN_RE.finditer(text):
        if m["name"] not in blocks:
            raise HevError(f"{where}: block {m['name']!r} has no matching '{end(m['name'])}'")
    return blocks


def replace_block(text: str, name: str, body: str, where: str = "") -> str:
    """`text` with the body of block `name` replaced by `body` (a trailing newline is added)."""
    read_blocks(text, where)  # well-formed first
    body = body if body.endswith("\n") else body + "\n"
    pattern = re.compile("^" + re.escape(begin(name)) + r"\n.*?^" + re.escape(end(name)) + "$", re.S | re.M)
    if not pattern.search(text):
        raise HevError(f"{where}: no block {name!r} (add '{begin(name)}' and '{end(name)}' where it goes)")
    return pattern.sub(lambda _m: f"{begin(name)}\n{body}{end(name)}", text, count=1)


def read_file_blocks(path: Path) -> dict[str, str]:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise HevError(f"{path}: cannot read ({exc.strerror})") from exc
    return read_blocks(text, str(path))
