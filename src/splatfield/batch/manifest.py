"""The batch manifest: ``DIR/manifest.jsonl``, one JSON line per finished task, appended as tasks finish.

A line holds ``input``, ``output``, ``status`` (``done`` or ``failed``), ``error`` (the one-line message, or
null), ``seconds`` and ``bytes`` (of the output). Each line is flushed and synced as it is written, so after a
crash the file holds every task that finished; a torn last line is ignored when the manifest is read. The
latest line of an input wins: a rerun appends, it never rewrites.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

MANIFEST_NAME = "manifest.jsonl"


@dataclass(frozen=True)
class Record:
    """What became of one task."""

    input: str
    output: str
    status: str
    error: str | None
    seconds: float
    bytes: int

    @property
    def done(self) -> bool:
        return self.status == "done"


def read_manifest(out_dir: str | os.PathLike) -> dict[str, Record]:
    """The latest record of each input in ``out_dir``'s manifest (empty if there is none)."""
    path = Path(out_dir) / MANIFEST_NAME
    records: dict[str, Record] = {}
    if not path.exists():
        return records
    for line in path.read_text().splitlines():
        try:
            record = Record(**json.loads(line))
        except (json.JSONDecodeError, TypeError):
            continue  # a line torn by a crash
        records[record.input] = record
    return records


class ManifestWriter:
    """Appends records to ``out_dir``'s manifest, each one on disk before :meth:`append` returns."""

    def __init__(self, out_dir: str | os.PathLike) -> None:
        self.path = Path(out_dir) / MANIFEST_NAME
        self._file = open(self.path, "a", encoding="utf-8")  # noqa: SIM115  (closed by close())
        if self._file.tell():  # a torn last line from a crash: start on a fresh line
            with open(self.path, "rb") as f:
                f.seek(-1, os.SEEK_END)
                if f.read(1) != b"\n":
                    self._file.write("\n")

    def append(self, record: Record) -> None:
        self._file.write(json.dumps(asdict(record)) + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> ManifestWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["MANIFEST_NAME", "ManifestWriter", "Record", "read_manifest"]
