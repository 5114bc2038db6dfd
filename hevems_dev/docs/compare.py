"""Block text against a fresh run: the words exactly, the numbers within a relative tolerance."""

from __future__ import annotations

import math
import re

# a number standing on its own (not inside an identifier such as a trip id or `cycle1`);
# thousands separators allowed
NUMBER_RE = re.compile(r"(?<![\w.])[-+]?(?:\d{1,3}(?:,\d{3})+|\d+)(?:\.\d+)?(?:[eE][-+]?\d+)?(?![\w])")


def split_numbers(line: str) -> tuple[list[str], list[float]]:
    """The line's text around its numbers, and the numbers (len(text) == len(numbers) + 1)."""
    parts, numbers, last = [], [], 0
    for m in NUMBER_RE.finditer(line):
        parts.append(line[last:m.start()])
        numbers.append(float(m.group().replace(",", "")))
        last = m.end()
    parts.append(line[last:])
    return parts, numbers


def relative_difference(a: float, b: float) -> float:
    if a == b:
        return 0.0
    scale = max(abs(a), abs(b))
    return math.inf if scale == 0 else abs(a - b) / scale


def line_difference(old: str, new: str, rel_tol: float) -> str | None:
    """None when the lines agree, else what differs first, in words."""
    old_text, old_nums = split_numbers(old)
    new_text, new_nums = split_numbers(new)
    if old_text != new_text or len(old_nums) != len(new_nums):
        return f"text differs: {old.strip()!r} -> {new.strip()!r}"
    for a, b in zip(old_nums, new_nums, strict=True):
        rel = relative_difference(a, b)
        if rel > rel_tol:
            return f"{a:g} -> {b:g} (relative {rel:.2g} > {rel_tol:g}) in {new.strip()!r}"
    return None


def differences(old: str, new: str, rel_tol: float) -> list[str]:
    """What differs between a block's text in the docs (`old`) and a fresh run (`new`), one
    entry per line (numbered from the block's first line); empty when they agree."""
    old_lines, new_lines = old.rstrip("\n").split("\n"), new.rstrip("\n").split("\n")
    out = []
    if len(old_lines) != len(new_lines):
        out.append(f"{len(old_lines)} lines in the docs, {len(new_lines)} from the run")
    for i, (a, b) in enumerate(zip(old_lines, new_lines, strict=False), start=1):
        diff = line_difference(a, b, rel_tol)
        if diff:
            out.append(f"line {i}: {diff}")
    return out
