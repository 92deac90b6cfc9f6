"""Durable episode results: ``episodes.csv`` and its append-only journal.

A leaderboard run appends every episode to the journal ``episodes.partial.csv`` the moment
it finishes, as one CSV line, flushed and ``fsync``-ed before the next one is taken: a run
that is killed (even by SIGKILL or a power cut) loses at most the episodes that were still
running, and ``softcontact-bench --resume`` continues from the rows on disk. At the end of
the run ``episodes.csv`` is written atomically in task order
(:func:`softcontact_env.tools.io.write_text_atomic`) and the journal removed; until then the
previous ``episodes.csv`` (and the summaries made from it) stay as they were.

Numbers round-trip exactly: a float is written as its ``repr`` (the shortest string that
reads back to the same double, ``nan`` and ``inf`` included), so the summary of a resumed run
equals an uninterrupted run's bit for bit.

Reading is defensive: a line that is not UTF-8, has the wrong number of cells, or a cell that
does not parse as its column's type (a torn last line after a kill, a hand edit) is dropped
with a note saying which line and why; it is never written back.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from softcontact_env.tools.io import write_text_atomic

__all__ = ["EpisodeStore"]

_BOOLS = {"True": True, "False": False}


class EpisodeStore:
    """``episodes.csv``: typed rows, appended durably one line at a time.

    Parameters
    ----------
    path : path
        The CSV file of a finished run; the journal is :attr:`journal` beside it.
    columns : sequence of str
        The columns, in order (the header).
    types : mapping of str to type, optional
        ``str``, ``int``, ``bool`` or ``float`` per column; columns not named are floats.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        columns: Iterable[str],
        types: Mapping[str, type] | None = None,
    ):
        self.path = Path(path)
        #: the journal of the run in progress (``episodes.partial.csv``)
        self.journal = self.path.with_name(f"{self.path.stem}.partial{self.path.suffix}")
        self.columns = tuple(columns)
        self.types = {c: (types or {}).get(c, float) for c in self.columns}
        for c, tp in self.types.items():
            if tp not in (str, int, bool, float):
                raise ValueError(f"types[{c!r}]={tp!r}: must be str, int, bool or float")
        self._file = None

    # -- cells ----------------------------------------------------------------------------
    def _format_cell(self, column: str, value) -> str:
        tp = self.types[column]
        if tp is float:
            return repr(float(value))
        if tp is bool:
            return repr(bool(value))
        if tp is int:
            if isinstance(value, (bool, np.bool_)) or int(value) != value:
                raise ValueError(f"{column}={value!r}: must be an integer")
            return str(int(value))
        return " ".join(str(value).splitlines())

    def _parse_cell(self, column: str, text: str):
        tp = self.types[column]
        if tp is str:
            return text
        if tp is bool:
            if text not in _BOOLS:
                raise ValueError(f"{column}={text!r} is not True/False")
            return _BOOLS[text]
        if tp is int:
            try:
                return int(text)
            except ValueError:
                raise ValueError(f"{column}={text!r} is not an integer") from None
        try:
            return float(text)
        except ValueError:
            raise ValueError(f"{column}={text!r} is not a number") from None

    def format_line(self, row: Mapping) -> str:
        """One CSV line (with its newline) of ``row``; every column must be present."""
        missing = [c for c in self.columns if c not in row]
        if missing:
            raise ValueError(f"row {dict(row)!r}: no {missing[0]!r}")
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(
            [self._format_cell(c, row[c]) for c in self.columns]
        )
        return buf.getvalue()

    def parse_line(self, text: str) -> dict:
        """The typed row of one CSV line; ``ValueError`` saying which cell is bad."""
        cells = next(csv.reader([text]), [])
        if len(cells) != len(self.columns):
            raise ValueError(f"{len(cells)} cells, expected {len(self.columns)}")
        return {c: self._parse_cell(c, v) for c, v in zip(self.columns, cells, strict=True)}

    def roundtrip(self, row: Mapping) -> dict:
        """``row`` exactly as it reads back from the file (types normalised)."""
        return self.parse_line(self.format_line(row).rstrip("\n"))

    def _text(self, rows: Iterable[Mapping]) -> str:
        return ",".join(self.columns) + "\n" + "".join(self.format_line(r) for r in rows)

    # -- the file --------------------------------------------------------------------------
    def read(self) -> tuple[list[dict], list[str]]:
        """The rows that parse, of the finished file then of the journal, and one note per
        line dropped (``"<file> line N: why"``).

        A missing file has no rows; a file whose header is not :attr:`columns` (written by
        another version) gives no rows and one note."""
        rows, notes = [], []
        for path in (self.path, self.journal):
            r, n = self._read(path)
            rows += r
            notes += n
        return rows, notes

    def read_journal(self) -> tuple[list[dict], list[str]]:
        """Like :meth:`read`, of the journal only."""
        return self._read(self.journal)

    def _read(self, path: Path) -> tuple[list[dict], list[str]]:
        if not path.is_file():
            return [], []
        lines = path.read_bytes().split(b"\n")
        if lines and lines[-1] == b"":
            lines.pop()
        if not lines:
            return [], []
        header = lines[0].decode("utf-8", errors="replace").rstrip("\r")
        if header.split(",") != list(self.columns):
            return [], [f"{path}: its header is not {','.join(self.columns)}: rows not reused"]
        rows, notes = [], []
        for n, raw in enumerate(lines[1:], start=2):
            try:
                text = raw.decode("utf-8")
            except UnicodeDecodeError:
                notes.append(f"{path} line {n}: not UTF-8: dropped")
                continue
            try:
                rows.append(self.parse_line(text.rstrip("\r")))
            except ValueError as exc:
                notes.append(f"{path} line {n}: {exc}: dropped")
        return rows, notes

    def start(self, rows: Iterable[Mapping] = ()) -> None:
        """Begin a journal with the header and ``rows`` (written atomically), open for
        :meth:`append`."""
        self.close()
        write_text_atomic(self.journal, self._text(rows))
        self._file = open(self.journal, "a", encoding="utf-8", newline="")

    def append(self, row: Mapping) -> None:
        """Append one row to the journal and make it durable (flush + fsync)."""
        if self._file is None:
            raise ValueError(f"{self.journal}: call start() before append()")
        self._file.write(self.format_line(row))
        self._file.flush()
        os.fsync(self._file.fileno())

    def finish(self, rows: Iterable[Mapping]) -> None:
        """Write :attr:`path` atomically with ``rows`` in their order; remove the journal."""
        self.close()
        write_text_atomic(self.path, self._text(rows))
        self.journal.unlink(missing_ok=True)

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> EpisodeStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
