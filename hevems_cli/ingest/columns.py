"""A file's channels, held in memory (an Excel sheet) or spilled to disk (a CSV read in chunks).

The ingest looks at a whole file only through the time and speed arrays; every other channel is
needed a block or a trip at a time (duplicates, GPS and SoC checks, the acceleration check, the
resampling of each trip). `Columns.spilled` writes each chunk of a CSV to one float64 file per
channel in a temporary folder and reads back slices with plain file reads (page cache, not the
process's memory), so a CSV's peak memory does not grow with its channels. `Columns.in_memory`
gives the same interface over arrays. The values are the same float64 numbers either way.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from hevems_cli.io import write_failed

BLOCK_ROWS = 1 << 16  # rows per block when a channel is walked through (512 KiB of float64)
_ITEM = np.dtype(np.float64).itemsize


class Columns:
    """Float64 channels of equal length `n`, by canonical key."""

    def __init__(self, arrays: dict[str, np.ndarray] | None = None, folder: Path | None = None):
        self._arrays = arrays if arrays is not None else {}
        self._folder = folder
        self._files: dict[str, Path] = {}
        self.n = len(next(iter(self._arrays.values()))) if self._arrays else 0

    @classmethod
    def in_memory(cls, arrays: dict[str, np.ndarray]) -> Columns:
        return cls(dict(arrays))

    @classmethod
    def spilled(cls, work_dir: Path | None = None) -> Columns:
        return cls({}, Path(tempfile.mkdtemp(prefix="hev-ingest-", dir=work_dir)))

    # -- building (spilled) ------------------------------------------------------------------
    def append(self, key: str, values: np.ndarray) -> None:
        """Add rows at the end of `key` (spilled columns; every key gets the same rows)."""
        path = self._files.setdefault(key, self._folder / f"{len(self._files):03d}.f8")
        try:
            with open(path, "ab") as f:
                np.ascontiguousarray(values, dtype=np.float64).tofile(f)
        except OSError as exc:
            raise write_failed(path, exc) from exc

    def seal(self) -> None:
        """After the last append: the common length."""
        if self._files:
            self.n = next(iter(self._files.values())).stat().st_size // _ITEM

    def close(self) -> None:
        """Remove the spill folder (idempotent)."""
        if self._folder is not None:
            shutil.rmtree(self._folder, ignore_errors=True)
            self._files.clear()

    # -- reading ---------------------------------------------------------------------------
    def keys(self) -> list[str]:
        return list(self._arrays) + list(self._files)

    def __contains__(self, key: str) -> bool:
        return key in self._arrays or key in self._files

    def __len__(self) -> int:
        return len(self._arrays) + len(self._files)

    def slice(self, key: str, lo: int, hi: int) -> np.ndarray:
        """Rows [lo, hi) of `key` (a view for in-memory columns: do not write to it)."""
        if key in self._arrays:
            return self._arrays[key][lo:hi]
        lo, hi = max(0, lo), min(self.n, hi)
        with open(self._files[key], "rb") as f:
            f.seek(lo * _ITEM)
            return np.fromfile(f, dtype=np.float64, count=max(0, hi - lo))

    def take(self, key: str, idx: np.ndarray) -> np.ndarray:
        """The values at the sorted row indices `idx`."""
        if key in self._arrays:
            return self._arrays[key][idx]
        out = np.empty(len(idx))
        for lo in range(0, self.n, BLOCK_ROWS):
            a, b = np.searchsorted(idx, [lo, lo + BLOCK_ROWS])
            if b > a:
                out[a:b] = self.slice(key, lo, lo + BLOCK_ROWS)[idx[a:b] - lo]
        return out

    def pop(self, key: str) -> np.ndarray:
        """The whole column as a writable array, removed from the set."""
        if key in self._arrays:
            return self._arrays.pop(key)
        arr = self.slice(key, 0, self.n)
        self._files.pop(key).unlink(missing_ok=True)
        return arr

    def blocks(self, key: str) -> Iterator[tuple[int, np.ndarray]]:
        """(first row, values) of `key`, BLOCK_ROWS rows at a time."""
        for lo in range(0, self.n, BLOCK_ROWS):
            yield lo, self.slice(key, lo, lo + BLOCK_ROWS)

    # -- changing --------------------------------------------------------------------------
    def set_nan(self, key: str, idx: np.ndarray) -> None:
        """Blank the rows `idx` (sorted) of `key`."""
        if key in self._arrays:
            self._arrays[key][idx] = np.nan
            return
        with open(self._files[key], "r+b") as f:
            for lo in range(0, self.n, BLOCK_ROWS):
                a, b = np.searchsorted(idx, [lo, lo + BLOCK_ROWS])
                if b == a:
                    continue
                f.seek(lo * _ITEM)
                block = np.fromfile(f, dtype=np.float64, count=min(BLOCK_ROWS, self.n - lo))
                block[idx[a:b] - lo] = np.nan
                f.seek(lo * _ITEM)
                block.tofile(f)

    def compact(self, keep: np.ndarray) -> None:
        """Keep only the rows where `keep` (bool, length n) is true, in every column."""
        for key in list(self._arrays):
            self._arrays[key] = self._arrays[key][keep]
        for key, path in self._files.items():
            new = path.with_suffix(".new")
            try:
                with open(new, "wb") as out:
                    for lo, block in self.blocks(key):
                        block[keep[lo:lo + len(block)]].tofile(out)
            except OSError as exc:
                raise write_failed(new, exc) from exc
            new.replace(path)
        self.n = int(keep.sum())
