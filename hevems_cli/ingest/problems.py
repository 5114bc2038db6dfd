"""A rejected file: the one-line reason plus, where known, the row and column it points at."""

from __future__ import annotations

from hevems_cli.errors import InputError


class BadFile(InputError):
    """Raised for a file that cannot be ingested; the batch quarantines it and goes on."""

    def __init__(self, message: str, row: int | None = None, column: str | None = None):
        super().__init__(message)
        self.row = row
        self.column = column

    def record(self, file: str) -> dict:
        rec = {"file": file, "reason": str(self)}
        if self.row is not None:
            rec["row"] = int(self.row)
        if self.column is not None:
            rec["column"] = self.column
        return rec
