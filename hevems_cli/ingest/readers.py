"""Read one log file (.xlsx with one or more sheets, or .csv) into canonical SI arrays.

Excel goes through fastexcel (Rust calamine), several times faster than openpyxl; an openpyxl
reader is kept only so the benchmark can compare against it on the same file. Only the mapped
columns are decoded. A workbook is held in memory (calamine parses a sheet whole); a CSV is read
in chunks whose channels go to a spill on disk (ingest/columns.py), only its time held whole.
A bad file raises `BadFile` (an InputError) naming the file, the sheet/row/
column and the mapping key, so the batch can quarantine it and go on; a config mistake raises a
plain InputError, which stops the run.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path

import fastexcel
import numpy as np
import pandas as pd

from hevems_cli.configs.ingest import (
    DECIMAL_CHAR,
    SEPARATOR_CHAR,
    CsvDecimal,
    CsvSeparator,
    IngestOptions,
    Reader,
    SourceConfig,
    TimeKind,
    TimeUnit,
    VehicleIdFrom,
)
from hevems_cli.errors import InputError, OutputWriteError
from hevems_cli.ingest.columns import Columns
from hevems_cli.ingest.problems import BadFile
from hevems_cli.ingest.units import factor

EXCEL_SUFFIXES = (".xlsx", ".xlsm")
TIME_UNIT_S = {TimeUnit.s: 1.0, TimeUnit.ms: 1e-3}
CSV_SNIFF_BYTES = 1 << 16
CSV_CHUNK_ROWS = IngestOptions.csv_chunk_rows  # the schema's default, for callers outside a batch
_DECIMAL_COMMA = re.compile(r"[-+]?\d+,\d+")
_DECIMAL_POINT = re.compile(r"[-+]?\d*\.\d+([eE][-+]?\d+)?")


@dataclass
class RawLog:
    """A file's samples in file order: time in s (epoch seconds for datetimes), channels in SI
    (the speed among them; in memory for a workbook, spilled to disk for a CSV)."""

    path: Path
    time_s: np.ndarray
    channels: Columns
    row: np.ndarray | None  # the file's row number of each sample (header = row 1); None: i + 2
    sheet: np.ndarray | None  # index into `sheets`; None: all in sheets[0]
    sheets: list[str]
    columns_in_file: int  # every column of the file, mapped or not (cells = rows x this)
    start_is_datetime: bool
    notes: list[str] = field(default_factory=list)

    def row_at(self, i: int) -> int:
        """The file's row number of sample `i`, for messages."""
        return int(self.row[i]) if self.row is not None else int(i) + 2

    def where(self, i: int) -> str:
        name = self.sheets[int(self.sheet[i]) if self.sheet is not None else 0]
        return f"{f'sheet {name!r} ' if name else ''}row {self.row_at(i)}"


def _wanted(src: SourceConfig) -> dict[str, str]:
    """logger column -> canonical key (time is '__time__')."""
    cols = {src.time.column: "__time__"}
    for key, ch in src.columns.items():
        if not ch.column:
            raise InputError(f"source {src.name}: columns.{key}.column: empty column name")
        factor(key, ch.unit, src.name)
        cols[ch.column] = key
    return cols


def _choice(src: SourceConfig, owner, attr: str, kind: type[Enum], what: str) -> None:
    """A closed choice given as text (a SourceConfig built in code) becomes its Enum member."""
    value = getattr(owner, attr)
    try:
        setattr(owner, attr, kind(value))
    except ValueError as exc:
        raise InputError(f"source {src.name}: {what}: {value!r} is not one of "
                         f"{', '.join(m.value for m in kind)}") from exc


def check_source(src: SourceConfig) -> None:
    """Config mistakes (unknown channel or unit, no speed mapping) fail the run, not one file."""
    for owner, attr, kind, what in ((src.time, "kind", TimeKind, "time.kind"), (src.time, "unit", TimeUnit, "time.unit"),
                                    (src, "vehicle_id_from", VehicleIdFrom, "vehicle_id_from"),
                                    (src, "csv_separator", CsvSeparator, "csv_separator"),
                                    (src, "csv_decimal", CsvDecimal, "csv_decimal")):
        _choice(src, owner, attr, kind, what)
    _wanted(src)
    for key in src.required:
        if key not in src.columns:
            raise InputError(f"source {src.name}: required channel '{key}' has no entry in columns")
    if "speed_mps" not in src.columns:
        raise InputError(f"source {src.name}: columns.speed_mps: the speed channel must be mapped")
    if src.segment.repair_max_s > src.segment.trip_gap_s:
        raise InputError(f"source {src.name}: segment.repair_max_s ({src.segment.repair_max_s:g}) is longer "
                         f"than segment.trip_gap_s ({src.segment.trip_gap_s:g})")
    if src.vehicle_id_from == VehicleIdFrom.fixed and not src.vehicle_id:
        raise InputError(f"source {src.name}: vehicle_id_from=fixed needs vehicle_id")
    if src.resample_dt_s <= 0:
        raise InputError(f"source {src.name}: resample_dt_s must be > 0, got {src.resample_dt_s}")
    if src.csv_separator == CsvSeparator.comma and src.csv_decimal == CsvDecimal.comma:
        raise InputError(f"source {src.name}: csv_decimal=comma needs csv_separator semicolon, tab or auto")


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


def _text_cells(values, arr: np.ndarray, text_of=None) -> tuple[np.ndarray | None, pd.Series | None]:
    """Where a numeric column held text (not just an empty cell): (mask, the cells as text), or
    (None, None) when every cell was a number or empty."""
    bad = np.isnan(arr)
    if not bad.any():
        return None, None
    raw = text_of() if text_of is not None else pd.Series(values)
    raw = pd.Series(raw).astype("string").reset_index(drop=True)  # a later chunk's index starts past 0
    text = raw.notna() & (raw.str.strip() != "") & pd.Series(bad)
    text = text.fillna(False).to_numpy(bool)
    return (text, raw) if text.any() else (None, None)


def _text_error(path: Path, sheet: str, column: str, key: str, row: int, text: str, count: int) -> BadFile:
    where = f" sheet {sheet!r}" if sheet else ""
    return BadFile(f"{path}:{where} row {row} column '{column}' (columns.{key}): text "
                   f"{text[:20]!r} in a numeric column ({count} such cells)", row=row, column=column)


def _numeric(path: Path, sheet: str, column: str, key: str, values, src: SourceConfig,
             text_of=None) -> np.ndarray:
    """Float array; a text cell in a numeric column fails naming row, column and the text."""
    arr = pd.to_numeric(pd.Series(values), errors="coerce").to_numpy(float)
    text, raw = _text_cells(values, arr, text_of)
    if text is not None:
        i = int(np.flatnonzero(text)[0])
        raise _text_error(path, sheet, column, key, i + 2, str(raw.iloc[i]), int(text.sum()))
    return arr


def _times(path: Path, sheet: str, values, src: SourceConfig, first_row: int = 2) -> np.ndarray:
    """Seconds: datetimes -> epoch seconds (as logged, no time zone); numbers x time.unit.
    `first_row`: the file's row of values[0] (header = row 1), for messages."""
    tc = src.time
    where = f" sheet {sheet!r}" if sheet else ""
    s = pd.Series(values)
    if tc.kind == TimeKind.seconds:
        arr = pd.to_numeric(s, errors="coerce").to_numpy(float)
        text, raw = _text_cells(s, arr)
        if text is not None:
            i = int(np.flatnonzero(text)[0])
            raise _text_error(path, sheet, tc.column, "time", i + first_row, str(raw.iloc[i]), int(text.sum()))
        return arr * TIME_UNIT_S[TimeUnit(tc.unit)]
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
        raise BadFile(f"{path}:{where} row {i + first_row} column '{tc.column}' (time.column): "
                      f"{str(s.iloc[i])[:30]!r} is not a date/time", row=i + first_row, column=tc.column)
    ns = dt.to_numpy(dtype="datetime64[ns]").astype(np.int64)
    return ns / 1e9


def _joined(arrays: list[np.ndarray]) -> np.ndarray:
    """The arrays end to end as one writable float64 array (no copy for one writable part)."""
    if len(arrays) == 1:
        a = np.asarray(arrays[0], dtype=float)
        return a if a.flags.writeable and a.flags.owndata else a.copy()
    return np.concatenate(arrays).astype(float, copy=False)


def _assemble(path: Path, src: SourceConfig, parts: list[tuple[str, dict, int]], columns_in_file: int,
              notes: list[str]) -> RawLog:
    if not parts:
        raise BadFile(f"{path}: no data rows (every sheet is empty)")
    keys = sorted(set().union(*(p[1].keys() for p in parts)) - {"__time__"})
    chans = {}
    for k in keys:  # one column at a time, the parts' copy let go at once: memory ~ one copy of the file
        cols = [p[1].pop(k, None) for p in parts]
        arr = _joined([c if c is not None else np.full(p[2], np.nan) for c, p in zip(cols, parts, strict=True)])
        del cols
        f = factor(k, src.columns[k].unit, src.name)
        if f != 1.0:
            np.multiply(arr, f, out=arr)  # in place: the same values as arr * f
        chans[k] = arr
    time = _joined([p[1].pop("__time__") for p in parts])
    rows = np.concatenate([np.arange(2, p[2] + 2, dtype=np.int64) for p in parts])
    sheet = np.concatenate([np.full(p[2], i, dtype=np.int16) for i, p in enumerate(parts)])
    return RawLog(path, time, Columns.in_memory(chans), rows, sheet, [p[0] for p in parts], columns_in_file,
                  src.time.kind == TimeKind.datetime, notes)


def _read_xlsx_fastexcel(path: Path, src: SourceConfig) -> RawLog:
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
    if src.time.kind == TimeKind.seconds:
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


def _sniff_lines(path: Path) -> list[str]:
    """The first non-empty lines of a CSV (for detecting its separator and decimal mark)."""
    try:
        with open(path, "rb") as f:
            head = f.read(CSV_SNIFF_BYTES)
    except OSError as exc:
        raise BadFile(f"{path}: cannot read ({exc.strerror})") from exc
    lines = head.decode("utf-8-sig", errors="replace").splitlines()
    if len(head) == CSV_SNIFF_BYTES:
        lines = lines[:-1]  # the last line may be cut
    lines = [ln for ln in lines if ln.strip()]
    if not lines:
        raise BadFile(f"{path}: empty file (no header, no data rows)")
    return lines[:50]


def csv_format(path: Path, src: SourceConfig) -> tuple[str, str]:
    """(separator, decimal mark) of a CSV: as configured, or detected where that is unambiguous
    (the one separator of , ; tab in the header; a decimal comma where the numbers use it)."""
    lines = _sniff_lines(path)
    sep = SEPARATOR_CHAR.get(CsvSeparator(src.csv_separator))
    if sep is None:
        found = [c for c in (",", ";", "\t") if c in lines[0]]
        if len(found) > 1:
            raise BadFile(f"{path}: cannot tell the CSV separator (the header has {' and '.join(map(repr, found))}); "
                          f"set csv_separator (comma, semicolon, tab) in source {src.name}")
        sep = found[0] if found else ","
    dec = DECIMAL_CHAR.get(CsvDecimal(src.csv_decimal))
    if dec is None:
        fields = [f.strip().strip('"') for ln in lines[1:] for f in ln.split(sep)]
        comma = sum(bool(_DECIMAL_COMMA.fullmatch(f)) for f in fields) if sep != "," else 0
        point = sum(bool(_DECIMAL_POINT.fullmatch(f)) for f in fields)
        if comma and point:
            raise BadFile(f"{path}: cannot tell the decimal mark (numbers written both with ',' and '.'); "
                          f"set csv_decimal (point, comma) in source {src.name}")
        dec = "," if comma else "."
    return sep, dec


def _one_column_hint(path: Path, present: list[str], sep: str) -> None:
    """A header read as one column holding another separator: say so (not 'column missing')."""
    if len(present) == 1:
        other = [c for c in (",", ";", "\t") if c != sep and c in present[0]]
        if other:
            raise BadFile(f"{path}: the header is one column {present[0][:40]!r} with separator {sep!r}; "
                          f"the file looks {other[0]!r}-separated (set csv_separator, or auto)")


def _not_utf8(path: Path, exc: UnicodeDecodeError) -> BadFile:
    return BadFile(f"{path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start}); "
                   f"save the log as UTF-8")


def _csv_error(path: Path, exc: Exception) -> BadFile:
    if isinstance(exc, UnicodeDecodeError):
        return _not_utf8(path, exc)
    if isinstance(exc, pd.errors.EmptyDataError):
        return BadFile(f"{path}: empty file (no header, no data rows)")
    return BadFile(f"{path}: cannot read as CSV ({type(exc).__name__}: {str(exc)[:120]})")


@dataclass
class _CsvColumn:
    """One mapped CSV column read chunk by chunk into the spill (in SI), and its first problem."""

    col: str
    key: str
    factor: float = 1.0
    error: BadFile | None = None
    first_text: tuple[int, str] | None = None  # (file row, cell) of the first text cell
    text_count: int = 0

    def take(self, path: Path, src: SourceConfig, values: pd.Series, first_row: int, out: Columns) -> None:
        if self.error is not None:
            return
        if self.key == "__time__":
            try:
                out.append(self.key, _times(path, "", values, src, first_row))
            except BadFile as exc:
                self.error = exc
            return
        arr = pd.to_numeric(values, errors="coerce").to_numpy(float)
        text, raw = _text_cells(values, arr)
        if text is not None:
            i = int(np.flatnonzero(text)[0])
            self.first_text = self.first_text or (first_row + i, str(raw.iloc[i]))
            self.text_count += int(text.sum())
        if self.factor != 1.0:
            arr = arr * self.factor  # the same values as the whole column x factor
        out.append(self.key, arr)

    def problem(self, path: Path) -> BadFile | None:
        if self.first_text is not None:
            return _text_error(path, "", self.col, self.key, *self.first_text, self.text_count)
        return self.error


def _csv_chunks(path: Path, use: list[str], opts: dict, chunk_rows: int):
    """The mapped columns, `chunk_rows` rows at a time (0: the whole file as one chunk)."""
    if chunk_rows <= 0:
        yield pd.read_csv(path, usecols=use, low_memory=False, **opts)
        return
    with pd.read_csv(path, usecols=use, chunksize=chunk_rows, low_memory=False, **opts) as chunks:
        yield from chunks


def _read_csv(path: Path, src: SourceConfig, chunk_rows: int = 0, work_dir: Path | None = None) -> RawLog:
    """A CSV in chunks of `chunk_rows` rows (0: at once): the parser's memory (text cells, Python
    strings of the time column) is then bounded by the chunk, not the file; the result is the same.
    Each chunk's channels go to the spill (Columns.spilled, in `work_dir` or the system's temporary
    folder), so only the time array is held whole."""
    wanted = _wanted(src)
    sep, dec = csv_format(path, src)
    opts = {"sep": sep, "decimal": dec, "encoding": "utf-8-sig"}
    try:
        header = pd.read_csv(path, nrows=0, **opts)
    except Exception as exc:
        raise _csv_error(path, exc) from exc
    present = [str(c) for c in header.columns]
    _one_column_hint(path, present, sep)
    notes: list[str] = []
    _missing(path, src, set(present), "", notes)
    use = [c for c in present if c in wanted]
    cols = [_CsvColumn(c, wanted[c], 1.0 if wanted[c] == "__time__" else factor(wanted[c], src.columns[wanted[c]].unit, src.name))
            for c in use]
    spill = Columns.spilled(work_dir)
    try:
        _spill_csv(path, src, use, opts, chunk_rows, cols, spill)
        for c in cols:  # the first column with a problem, in the file's order (as a whole read finds it)
            if (bad := c.problem(path)) is not None:
                raise bad
        spill.seal()
        time = spill.pop("__time__")
    except BaseException:
        spill.close()
        raise
    return RawLog(path, time, spill, None, None, [""], len(present), src.time.kind == TimeKind.datetime, notes)


def _spill_csv(path: Path, src: SourceConfig, use: list[str], opts: dict, chunk_rows: int,
               cols: list[_CsvColumn], spill: Columns) -> int:
    """Parse the CSV chunk by chunk into `spill`; the number of data rows."""
    n = 0
    try:
        for chunk in _csv_chunks(path, use, opts, chunk_rows):
            for c in cols:
                c.take(path, src, chunk[c.col], n + 2, spill)
            n += len(chunk)
    except (BadFile, OutputWriteError):
        raise
    except Exception as exc:
        raise _csv_error(path, exc) from exc
    if n == 0:
        raise BadFile(f"{path}: no data rows (header only)")
    return n


def read_log(path: Path, src: SourceConfig, reader: Reader = Reader.fastexcel,
             csv_chunk_rows: int = CSV_CHUNK_ROWS, work_dir: Path | None = None) -> RawLog:
    """The file's mapped channels in SI, with the row of each sample for messages (a CSV read
    `csv_chunk_rows` rows at a time, 0: at once, its channels spilled under `work_dir`; an Excel
    workbook one sheet at a time, held in memory). The caller closes `raw.channels`."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in EXCEL_SUFFIXES:
        if Reader(reader) == Reader.openpyxl:
            return _read_xlsx_openpyxl(path, src)
        return _read_xlsx_fastexcel(path, src)
    if suffix == ".csv":
        return _read_csv(path, src, csv_chunk_rows, work_dir)
    raise BadFile(f"{path}: not a .xlsx or .csv file")
