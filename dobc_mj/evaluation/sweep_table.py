"""A sweep's output as data: one tidy CSV table, a row per episode, appended as episodes finish.

Why CSV through the standard library: the table is small (one row of scalars per episode: thousands of
rows, not millions), every tool reads it (pandas, polars, R, a spreadsheet), and appending a row is one
``write`` — the property resuming needs. Parquet (pyarrow, ~40 MB) would add nothing here but a dependency;
users who want it convert with one line of pandas.

Rows are keyed (``key_fields``). On restart :meth:`SweepTable.done` gives the keys already in the table, so
a sweep skips finished episodes. Each row is written with a single ``os.write`` of the whole encoded line
(SIGINT masked around it where the platform allows), so an interrupted sweep leaves only whole rows; a
truncated last line (a power cut, SIGKILL mid-write) is ignored when the table is read and overwritten by
the next append.
"""

from __future__ import annotations

import csv
import io
import math
import os
import signal
from pathlib import Path

__all__ = ["SweepTable", "format_value", "parse_value"]


def format_value(v) -> str:
    """Text of a cell: floats round-trip exactly (``repr``), None is empty, bools are true/false."""
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def parse_value(text: str, kind: type):
    """Inverse of :func:`format_value` for a column of type ``kind`` (float, int, bool or str)."""
    if text == "":
        return None
    if kind is bool:
        return text == "true"
    if kind is float:
        return float(text)
    if kind is int:
        return int(text)
    return text


class SweepTable:
    """A resumable CSV table of episodes.

    Parameters
    ----------
    path : path-like
        The CSV file (created with its header if missing).
    columns : dict
        Column name → type (float, int, bool, str), in table order.
    key_fields : sequence of str
        The columns that identify an episode.
    """

    def __init__(self, path, columns: dict, key_fields):
        self.path = Path(path)
        self.columns = dict(columns)
        self.key_fields = tuple(key_fields)
        missing = [k for k in self.key_fields if k not in self.columns]
        if missing:
            raise ValueError(f"key fields {missing} are not columns of the table")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if not self.path.exists() or self.path.stat().st_size == 0:
            self._write_line(self._encode(list(self.columns)), truncate=True)
        else:
            with self.path.open(newline="") as f:
                header = next(csv.reader(f), None)
            if header != list(self.columns):
                raise ValueError(f"{self.path}: its columns {header} are not this sweep's {list(self.columns)}; "
                                 "use another output folder")  # fmt: skip
            self._drop_partial_line()

    # ------------------------------------------------------------------ reading
    def rows(self) -> list[dict]:
        """Every whole row, typed."""
        with self.path.open(newline="") as f:
            text = f.read()
        if not text.endswith("\n"):
            text = text[: text.rfind("\n") + 1]
        reader = csv.reader(io.StringIO(text))
        next(reader, None)
        out = []
        for line_no, cells in enumerate(reader, start=2):
            if len(cells) != len(self.columns):
                raise ValueError(f"{self.path}, line {line_no}: {len(cells)} cells, expected {len(self.columns)}")
            out.append({k: parse_value(c, t) for (k, t), c in zip(self.columns.items(), cells)})
        return out

    def key(self, row: dict) -> tuple:
        return tuple(_norm(row[k]) for k in self.key_fields)

    def done(self) -> set:
        """Keys of the episodes already in the table."""
        return {self.key(r) for r in self.rows()}

    # ------------------------------------------------------------------ writing
    def append(self, row: dict) -> None:
        """Append one row (all columns) as one write."""
        unknown = set(row) - set(self.columns)
        if unknown:
            raise ValueError(f"row has columns the table does not: {sorted(unknown)}")
        # One row is one line: a newline inside a cell (an error message) becomes a space.
        cells = [format_value(row.get(k)).replace("\r", " ").replace("\n", " ") for k in self.columns]
        self._write_line(self._encode(cells))

    @staticmethod
    def _encode(cells: list[str]) -> bytes:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(cells)
        return buf.getvalue().encode()

    def _write_line(self, data: bytes, truncate: bool = False) -> None:
        flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if truncate else os.O_APPEND)
        masked = hasattr(signal, "pthread_sigmask")
        if masked:
            old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        try:
            fd = os.open(self.path, flags, 0o644)
            try:
                written = os.write(fd, data)
                if written != len(data):  # not seen on regular files; never leave half a row
                    os.ftruncate(fd, os.lseek(fd, 0, os.SEEK_END) - written)
                    raise OSError(f"{self.path}: short write ({written} of {len(data)} bytes)")
                os.fsync(fd)
            finally:
                os.close(fd)
        finally:
            if masked:
                signal.pthread_sigmask(signal.SIG_SETMASK, old)

    def _drop_partial_line(self) -> None:
        with self.path.open("rb") as f:
            data = f.read()
        if data and not data.endswith(b"\n"):
            with self.path.open("r+b") as f:
                f.truncate(data.rfind(b"\n") + 1)


def _norm(v):
    """Key cells compare as written: floats through their text (what a reread gives back)."""
    if isinstance(v, float):
        return float(format_value(v)) if math.isfinite(v) else format_value(v)
    return v
