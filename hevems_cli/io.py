"""Atomic writes (temporary file + rename) and content hashes: no half-written output, ever."""

from __future__ import annotations

import errno
import hashlib
import json
import math
import os
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hevems_cli.errors import OutputWriteError

if TYPE_CHECKING:  # pandas is imported where a DataFrame is written: ~0.3 s of CPU `hev dp` does without
    import pandas as pd


def _umask() -> int:
    """The process umask (reading it means setting it: set it straight back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write(path: Path, write: Callable[[Path], None]) -> Path:
    """Call `write(tmp)` on a temporary file beside `path`, then rename it over `path`.

    The one way this project writes an output file: a reader never sees a half-written file, and
    a failed write leaves the old file (or none) in place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        # mkstemp makes the file 0600; the output gets the mode a plain open() would give it
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except OSError as exc:  # a full disk (ENOSPC), a quota, EFBIG ...: one line naming the output
        Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OutputWriteError):
            raise
        raise write_failed(path, exc) from exc
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_failed(path: Path, exc: OSError) -> OutputWriteError:
    """The one-line error for an output that could not be written (nothing of it was left)."""
    # the system's words for the errno (pyarrow's strerror is a paragraph), else the first line
    reason = os.strerror(exc.errno) if exc.errno else \
        exc.strerror or (str(exc).splitlines() or [type(exc).__name__])[0][:160]
    code = f", errno {exc.errno} {errno.errorcode.get(exc.errno, '')}".rstrip() if exc.errno else ""
    err = OutputWriteError(f"{path}: cannot write ({reason}{code}); nothing of it was written")
    err.errno = exc.errno  # not filename: str() stays the message
    return err


def write_bytes_atomic(path: Path, data) -> Path:
    """`data` (bytes, or a buffer such as BytesIO.getbuffer()) as the file `path`."""
    return atomic_write(path, lambda p: p.write_bytes(data))


def _clean(obj):
    """JSON-safe: numpy scalars to Python, non-finite floats to None."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, str | bytes):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_json_atomic(path: Path, obj) -> Path:
    return atomic_write(path, lambda p: p.write_text(json.dumps(_clean(obj), indent=2, sort_keys=False) + "\n"))


# numpy dtype -> pandas' name for it in the b"pandas" schema metadata (pyarrow.pandas_compat)
_PANDAS_TYPES = {np.dtype(np.float64): "float64", np.dtype(np.int64): "int64", np.dtype(np.bool_): "bool"}


def _pandas_version() -> str:
    import sys
    from importlib.metadata import version

    pd_mod = sys.modules.get("pandas")
    return pd_mod.__version__ if pd_mod is not None else version("pandas")


def _arrow_array(a: np.ndarray):
    """A numpy column as an Arrow array, built from its buffers: `pa.array` (and `pa.table`) would
    import pandas to check the argument's type."""
    import pyarrow as pa

    if a.dtype == np.bool_:
        return pa.Array.from_buffers(pa.bool_(), len(a), [None, pa.py_buffer(np.packbits(a, bitorder="little"))])
    return pa.Array.from_buffers(pa.from_numpy_dtype(a.dtype), len(a), [None, pa.py_buffer(a)])


def _table_from_columns(columns: Mapping[str, np.ndarray]):
    """The Arrow table `pa.Table.from_pandas(pd.DataFrame(columns), preserve_index=False)` makes,
    b"pandas" metadata included (so the file is the same, byte for byte: tests/integration/test_startup.py),
    for float64 / int64 / bool columns, without importing pandas; None for anything else (other
    dtypes, NaN, which pandas writes as null)."""
    import pyarrow as pa

    arrays = {str(k): np.ascontiguousarray(v) for k, v in columns.items()}
    if any(a.ndim != 1 or a.dtype not in _PANDAS_TYPES or (a.dtype.kind == "f" and np.isnan(a).any())
           for a in arrays.values()):
        return None
    meta = {"index_columns": [], "column_indexes": [],
            "columns": [{"name": k, "field_name": k, "pandas_type": _PANDAS_TYPES[a.dtype],
                         "numpy_type": str(a.dtype), "metadata": None} for k, a in arrays.items()],
            "attributes": {}, "creator": {"library": "pyarrow", "version": pa.__version__},
            "pandas_version": _pandas_version()}
    table = pa.Table.from_arrays([_arrow_array(a) for a in arrays.values()], names=list(arrays))
    return table.replace_schema_metadata({b"pandas": json.dumps(meta).encode("utf8")})


def write_parquet_atomic(df: pd.DataFrame | Mapping[str, np.ndarray], path: Path, metadata: dict | None = None,
                         **options) -> Path:
    """Parquet with units in column names and provenance in the file's key-value metadata.

    `df`: a DataFrame, or a mapping of column name -> 1-D array (written without pandas, the same
    file as its DataFrame would give). `options` go to `pyarrow.parquet.write_table` (e.g.
    compression="zstd")."""
    import pyarrow.parquet as pq

    table = _parquet_table(df, metadata)
    return atomic_write(path, lambda p: pq.write_table(table, p, **options))


def _parquet_table(df, metadata: dict | None):
    import pyarrow as pa

    table = _table_from_columns(df) if isinstance(df, Mapping) else None
    if table is None:
        if isinstance(df, Mapping):
            import pandas as pd

            df = pd.DataFrame(df)
        table = pa.Table.from_pandas(df, preserve_index=False)
    if metadata:
        meta = dict(table.schema.metadata or {})
        meta.update({str(k).encode(): str(v).encode() for k, v in metadata.items()})
        table = table.replace_schema_metadata(meta)
    return table


def stage_parquet(df: pd.DataFrame | Mapping[str, np.ndarray], path: Path, metadata: dict | None = None,
                  **options) -> Path:
    """The file write_parquet_atomic(df, path, ...) would write, as a temporary file beside `path`
    (returned) that the caller renames over `path` (`os.replace`) or removes. A failed write
    leaves nothing and raises the one-line OutputWriteError naming `path`."""
    import pyarrow.parquet as pq

    path = Path(path)
    table = _parquet_table(df, metadata)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        pq.write_table(table, tmp, **options)
        os.chmod(tmp, 0o666 & ~_umask())
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise write_failed(path, exc) from exc
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return Path(tmp)


def sha256_file(path: Path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def sha256_json(obj) -> str:
    return hashlib.sha256(json.dumps(_clean(obj), sort_keys=True).encode()).hexdigest()
