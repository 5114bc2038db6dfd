"""Read one log file (.xlsx with one or more sheets, or .csv) into canonical SI arrays.

Excel goes through fastexcel (Rust calamine), several times faster than openpyxl; an openpyxl
reader is kept only so the benchmark can compare against it on the same file. Only the mapped
columns are decoded. A bad file raises `BadFile` (an InputError) naming the file, the sheet/row/
column and the mapping key, so the batch can quarantine it and go on; a config mistake raises a
plain InputError, which stops the run.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from hevems_cli.configs.ingest import SourceConfig
from hevems_cli.errors import InputError
from hevems_cli.ingest.problems import BadFile
from hevems_cli.ingest.units import factor

EXCEL_SUFFIXES = (".xlsx", ".xlsm")


@dataclass
class RawLog:
    """A file's samples in file order: time in s (epoch seconds for datetimes), channels in SI."""

    path: Path
    time_s: np.ndarray
    channels: dict[str, np.ndarray]
    row: np.ndarray  # the file's row number of each sample (header = row 1), for messages
    sheet: np.ndarray  # index into `sheets`
    sheets: list[str]
    columns_in_file: int  # every column of the file, mapped or not (cells = rows x this)
    start_is_datetime: bool
    notes: list[str] = field(default_factory=list)

    def where(self, i: int) -> str:
        name = self.sheets[int(self.sheet[i])]
        return f"{f'sheet {name!r} ' if name else ''}row {int(self.row[i])}"


def _wanted(src: SourceConfig) -> dict[str, str]:
    """logger column -> canonical key (time is '__time__')."""
    cols = {src.time.column: "__time__"}
    for key, ch in src.columns.items():
        if not ch.column:
            raise InputError(f"source {src.name}: columns.{key}.column: empty column name")
        factor(key, ch.unit, src.name)
        cols[ch.column] = key
    return cols


def check_source(src: SourceConfig) -> None:
    """Config mistakes (unknown channel or unit, no speed mapping) fail the run, not one file."""
    _wanted(src)
    for key in src.required:
        if key not in src.columns:
            raise InputError(f"source {src.name}: required channel '{key}' has no entry in columns")
    if "speed_mps" not in src.columns:
        raise InputError(f"source {src.name}: columns.speed_mps: the speed channel must be mapped")
    if src.segment.repair_max_s > src.segment.trip_gap_s:
        raise InputError(f"source {src.name}: segment.repair_max_s ({src.segment.repair_max_s:g}) is longer "
                         f"than segment.trip_gap_s ({src.segment.trip_gap_s:g})")
    if src.vehicle_id_from not in ("dir", "stem", "stem_prefix", "fixed") or \
            (src.vehicle_id_from == "fixed" and not src.vehicle_id):
        raise InputError(f"source {src.name}: vehicle_id_from: '{src.vehicle_id_from}' is not dir, stem, "
                         f"stem_prefix or fixed (fixed needs vehicle_id)")
    if src.resample_dt_s <= 0:
        raise InputError(f"source {src.name}: resample_dt_s must be > 0, got {src.resample_dt_s}")


def _missing(path: Path, src: SourceConfig, present: set[str], sheet: str, notes: list[str]) -> None:
    where = f" sheet {sheet!r}" if sheet else ""
    if src.time.column not in present:
        raise BadFile(f"{path}:{where} missing required time column '{src.time.column}' "
                      f"(source {src.name}, mapping key time.column)", column=src.time.column)
    for key in src.required:
        if key not in src.columns:
            raise InputError(f"source {src.name}: required channel '{key}' has no entry in columns")
        col = src.columns[key].column
        if col not in present:
            raise BadFile(f"{path}:{where} missing required column '{col}' "
                          f"(source {src.name}, mapping key columns.{key}); has {sorted(present)[:8]}", column=col)
    for key, ch in src.columns.items():
        if key not in src.required and ch.column not in present:
            notes.append(f"optional column '{ch.column}' (columns.{key}) not in{where or ' file'}")


def _numeric(path: Path, sheet: str, column: str, key: str, values, src: SourceConfig,
             text_of=None) -> np.ndarray:
    """Float array; a text cell in a numeric column fails naming row, column and the text."""
    where = f" sheet {sheet!r}" if sheet else ""
    arr = pd.to_numeric(pd.Series(values), errors="coerce").to_numpy(float)
    bad = np.isnan(arr)
    if bad.any():
        raw = text_of() if text_of is not None else pd.Series(values)
        raw = pd.Series(raw).astype("string")
        text = raw.notna() & (raw.str.strip() != "") & pd.Series(bad)
        text = text.fillna(False).to_numpy(bool)
        if text.any():
            i = int(np.flatnonzero(text)[0])
            raise BadFile(f"{path}:{where} row {i + 2} column '{column}' (columns.{key}): text "
                          f"{str(raw.iloc[i])[:20]!r} in a numeric column ({int(text.sum())} such cells)",
                          row=i + 2, column=column)
    return arr


def _times(path: Path, sheet: str, values, src: SourceConfig) -> np.ndarray:
    """Seconds: datetimes -> epoch seconds (as logged, no time zone); numbers x time.unit."""
    tc = src.time
    where = f" sheet {sheet!r}" if sheet else ""
    s = pd.Series(values)
    if tc.kind == "seconds":
        unit = {"s": 1.0, "ms": 1e-3}.get(tc.unit)
        if unit is None:
            raise InputError(f"source {src.name}: time.unit: '{tc.unit}' is not s or ms")
        return _numeric(path, sheet, tc.column, "time", s, src) * unit
    if tc.kind != "datetime":
        raise InputError(f"source {src.name}: time.kind: '{tc.kind}' is not datetime or seconds")
    if pd.api.types.is_datetime64_any_dtype(s.dtype):
        dt = s
    elif pd.api.types.is_numeric_dtype(s.dtype) and len(s) and s.notna().any():
        raise BadFile(f"{path}:{where} column '{tc.column}' (time.column) holds numbers, not date/times "
                      f"(declare time.kind=seconds if they are seconds)", column=tc.column)
    else:
        dt = pd.to_datetime(s, format=tc.format or "ISO8601", errors="coerce")
    bad = dt.isna().to_numpy()
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise BadFile(f"{path}:{where} row {i + 2} column '{tc.column}' (time.column): "
                      f"{str(s.iloc[i])[:30]!r} is not a date/time", row=i + 2, column=tc.column)
    ns = dt.to_numpy(dtype="datetime64[ns]").astype(np.int64)
    return ns / 1e9


def _assemble(path: Path, src: SourceConfig, parts: list[tuple[str, dict, int]], columns_in_file: int,
              notes: list[str]) -> RawLog:
    if not parts:
        raise BadFile(f"{path}: no data rows (every sheet is empty)")
    keys = sorted(set().union(*(p[1].keys() for p in parts)) - {"__time__"})
    chans = {k: np.concatenate([p[1].get(k, np.full(p[2], np.nan)) for p in parts]) for k in keys}
    time = np.concatenate([p[1]["__time__"] for p in parts])
    rows = np.concatenate([np.arange(2, p[2] + 2, dtype=np.int64) for p in parts])
    sheet = np.concatenate([np.full(p[2], i, dtype=np.int16) for i, p in enumerate(parts)])
    for k in keys:
        chans[k] = chans[k] * factor(k, src.columns[k].unit, src.name)
    return RawLog(path, time, chans, rows, sheet, [p[0] for p in parts], columns_in_file,
                  src.time.kind == "datetime", notes)


def _read_xlsx_fastexcel(path: Path, src: SourceConfig) -> RawLog:
    import fastexcel

    wanted = _wanted(src)
    try:
        reader = fastexcel.read_excel(str(path))
        names = list(reader.sheet_names)
    except Exception as exc:  # calamine: not a zip, truncated, not a workbook
        raise BadFile(f"{path}: cannot open as .xlsx (corrupt or truncated: "
                         f"{str(exc).splitlines()[0][:120]})") from exc
    chosen = src.sheets or names
    for s in chosen:
        if s not in names:
            raise BadFile(f"{path}: no sheet {s!r} (source {src.name}, sheets; has {names})")
    notes: list[str] = []
    parts: list[tuple[str, dict, int]] = []
    ncols = 0
    dtypes = {c: "float" for c, k in wanted.items() if k != "__time__"}
    if src.time.kind == "seconds":
        dtypes[src.time.column] = "float"
    for name in chosen:
        try:
            # one pass over the sheet: calamine parses it whole whatever is asked, so ask once
            sheet = reader.load_sheet(name, use_columns=lambda c: c.name in wanted, dtypes=dtypes)
            present = [c.name for c in sheet.available_columns()]
            table = sheet.to_arrow()
        except Exception as exc:
            raise BadFile(f"{path}: sheet {name!r} cannot be decoded ({str(exc).splitlines()[0][:160]})") from exc
        if not present:
            notes.append(f"sheet {name!r} is empty")
            continue
        _missing(path, src, set(present), name, notes)
        use = [c for c in table.column_names if c in wanted]
        n = table.num_rows
        if n == 0:
            notes.append(f"sheet {name!r} has a header but no data rows")
            continue
        ncols = max(ncols, len(present))
        data: dict[str, np.ndarray] = {}
        # calamine turns a text cell of a float column into null: re-read only such columns as text
        nully = [c for c in use if wanted[c] != "__time__" and table.column(c).null_count]
        text = None
        if nully:
            text = reader.load_sheet(name, use_columns=nully, dtypes={c: "string" for c in nully}).to_arrow()
        for col in use:
            key = wanted[col]
            arr = table.column(col)
            if key == "__time__":
                data[key] = _times(path, name, arr.to_pandas(), src)
                continue
            values = arr.to_numpy(zero_copy_only=False).astype(float, copy=False)
            if col in nully:
                values = _numeric(path, name, col, key, values, src,
                                  lambda col=col, text=text: text.column(col).to_pandas())
            data[key] = values
        parts.append((name, data, n))
    if not parts and notes:
        raise BadFile(f"{path}: no data rows ({'; '.join(notes[:3])})")
    return _assemble(path, src, parts, ncols, notes)


def _read_xlsx_openpyxl(path: Path, src: SourceConfig) -> RawLog:
    """The slow reference reader (pandas + openpyxl), same checks; used by `hev bench ingest`."""
    wanted = _wanted(src)
    try:
        frames = pd.read_excel(path, sheet_name=None, engine="openpyxl")
    except Exception as exc:
        raise BadFile(f"{path}: cannot open as .xlsx (corrupt or truncated: {str(exc)[:120]})") from exc
    names = src.sheets or list(frames)
    notes: list[str] = []
    parts = []
    ncols = 0
    for name in names:
        if name not in frames:
            raise BadFile(f"{path}: no sheet {name!r} (source {src.name}, sheets)")
        df = frames[name]
        if df.shape[1] == 0 or len(df) == 0:
            notes.append(f"sheet {name!r} is empty")
            continue
        _missing(path, src, set(map(str, df.columns)), name, notes)
        ncols = max(ncols, df.shape[1])
        data = {}
        for col in df.columns:
            key = wanted.get(str(col))
            if key == "__time__":
                data[key] = _times(path, name, df[col], src)
            elif key is not None:
                data[key] = _numeric(path, name, str(col), key, df[col], src)
        parts.append((name, data, len(df)))
    if not parts and notes:
        raise BadFile(f"{path}: no data rows ({'; '.join(notes[:3])})")
    return _assemble(path, src, parts, ncols, notes)


def _read_csv(path: Path, src: SourceConfig) -> RawLog:
    wanted = _wanted(src)
    try:
        header = pd.read_csv(path, nrows=0, sep=src.csv_separator)
    except pd.errors.EmptyDataError as exc:
        raise BadFile(f"{path}: empty file (no header, no data rows)") from exc
    except Exception as exc:
        raise BadFile(f"{path}: cannot read as CSV ({type(exc).__name__}: {str(exc)[:120]})") from exc
    present = [str(c) for c in header.columns]
    notes: list[str] = []
    _missing(path, src, set(present), "", notes)
    use = [c for c in present if c in wanted]
    try:
        df = pd.read_csv(path, usecols=use, sep=src.csv_separator, low_memory=False)
    except Exception as exc:
        raise BadFile(f"{path}: cannot read as CSV ({type(exc).__name__}: {str(exc)[:120]})") from exc
    if len(df) == 0:
        raise BadFile(f"{path}: no data rows (header only)")
    data = {}
    for col in use:
        key = wanted[col]
        data[key] = _times(path, "", df[col], src) if key == "__time__" else \
            _numeric(path, "", col, key, df[col], src)
    return _assemble(path, src, [("", data, len(df))], len(present), notes)


def read_log(path: Path, src: SourceConfig, reader: str = "fastexcel") -> RawLog:
    """The file's mapped channels in SI, with the row of each sample for messages."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in EXCEL_SUFFIXES:
        if reader == "fastexcel":
            return _read_xlsx_fastexcel(path, src)
        if reader == "openpyxl":
            return _read_xlsx_openpyxl(path, src)
        raise InputError(f"ingest.reader: '{reader}' is not fastexcel or openpyxl")
    if suffix == ".csv":
        return _read_csv(path, src)
    raise BadFile(f"{path}: not a .xlsx or .csv file")
