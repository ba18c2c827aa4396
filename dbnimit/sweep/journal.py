"""The sweep journal: per-item records streamed to disk as they finish, so a sweep resumes.

A journal is a JSON-lines file. Its first line is a header ``{"format": "dbnimit-sweep-journal",
"version": 1}``; every further line is one finished item ``{"key", "fingerprint", "record"}``.
Each line is written whole, flushed and fsynced before the next item is reported, so an interrupted
(even killed) sweep loses at most the items still running. A line cut short by a kill is the only
damage possible; it is dropped when the journal is opened again. The table files written at the end
of a sweep (JSON, CSV) go through :func:`dbnimit.fileio.atomic_write` as every other output.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Iterable

from ..errors import DataError, PathError
from .items import Item

__all__ = ["Journal", "FORMAT", "VERSION"]

FORMAT = "dbnimit-sweep-journal"
VERSION = 1


class Journal:
    """Append-only record store of one sweep (see the module docstring).

    ``Journal(path)`` reads what an earlier run of the same sweep left (if anything) and opens the file
    for appending; :meth:`done` gives the records that can be reused for ``items``; :meth:`add` appends one.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        if self.path.is_dir():
            raise PathError(f"{self.path}: expected a journal file, got a directory")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._records: dict[str, tuple[str, dict]] = {}
        if self.path.exists() and self.path.stat().st_size > 0:
            self._read()
        else:
            self._append({"format": FORMAT, "version": VERSION})

    def _read(self) -> None:
        data = self.path.read_bytes()
        end = data.rfind(b"\n") + 1
        if end < len(data):                   # a line cut short by a kill: drop it before appending
            with open(self.path, "r+b") as f:
                f.truncate(end)
                os.fsync(f.fileno())
            data = data[:end]
        lines = data.decode("utf-8", errors="replace").splitlines()
        try:
            header = json.loads(lines[0]) if lines else None
        except json.JSONDecodeError:
            header = None
        if not isinstance(header, dict) or header.get("format") != FORMAT:
            raise DataError(f"{self.path}: line 1: expected a header with format {FORMAT!r}; "
                            "not a dbnimit sweep journal (choose another output folder)")
        if header.get("version") != VERSION:
            raise DataError(f"{self.path}: version: expected {VERSION}, got {header.get('version')!r}")
        for n, line in enumerate(lines[1:], start=2):
            try:
                entry = json.loads(line)
                key, fp, record = entry["key"], entry["fingerprint"], entry["record"]
            except (json.JSONDecodeError, KeyError, TypeError):
                raise DataError(f"{self.path}: line {n}: expected a record {{key, fingerprint, record}}") from None
            self._records[str(key)] = (str(fp), record)   # a later line for the same key wins

    def _append(self, entry: dict[str, Any]) -> None:
        line = json.dumps(entry, separators=(",", ":"), allow_nan=True) + "\n"
        with open(self.path, "ab") as f:
            f.write(line.encode())
            f.flush()
            os.fsync(f.fileno())

    def done(self, items: Iterable[Item]) -> dict[int, dict]:
        """Records of earlier runs for those ``items`` whose fingerprint matches (by item index)."""
        out = {}
        for item in items:
            hit = self._records.get(item.key)
            if hit is not None and hit[0] == item.fingerprint:
                out[item.index] = hit[1]
        return out

    def add(self, item: Item, record: dict) -> None:
        """Append the record of a finished ``item`` (one fsynced line)."""
        self._append({"key": item.key, "fingerprint": item.fingerprint, "record": record})
        self._records[item.key] = (item.fingerprint, record)
