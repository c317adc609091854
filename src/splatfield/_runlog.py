"""What resumable runs (VAE training, scene fitting) share: an append-only CSV log that a resumed run trims to
its committed steps, and Ctrl-C held until the current step is whole."""

from __future__ import annotations

import csv
import os
import signal
import threading
from pathlib import Path

from ._atomic import atomic_write


class InterruptAtStepEnd:
    """Holds Ctrl-C (SIGINT) until the current step is whole, so the checkpoint written for it is consistent.

    Raising at once would leave the data stream and the RNG past the step's draws (or the weights half
    updated) while the step counter is not, and a resume from that checkpoint would take another path.
    A second Ctrl-C raises at once (the last committed checkpoint stays in charge). Signals only reach the
    main thread, so elsewhere nothing is installed and ``pending`` stays False.
    """

    pending = False

    def __enter__(self) -> InterruptAtStepEnd:
        self._installed = threading.current_thread() is threading.main_thread()
        if self._installed:
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum: int, frame: object) -> None:
        if self.pending:
            raise KeyboardInterrupt
        self.pending = True

    def __exit__(self, exc_type: type[BaseException] | None, *exc: object) -> None:
        if self._installed:
            # None: the previous handler was not set from Python; Python's own is the closest equivalent.
            signal.signal(signal.SIGINT, signal.default_int_handler if self._previous is None else self._previous)
        if self.pending and exc_type is None:
            raise KeyboardInterrupt  # arrived after the last step's check: that step is committed already


class CsvLog:
    """Append-only CSV, one row per logged step; on resume it keeps exactly the rows of the committed steps.

    Rows of later steps (written before the process died) are dropped, as is a last line without its
    newline: the row a process was killed while appending. Both are produced again by the resumed run.
    """

    def __init__(self, path: Path, committed_step: int | None) -> None:
        self.path = path
        self.fields: list[str] | None = None
        if committed_step is None:
            path.unlink(missing_ok=True)
            return
        if not path.exists():
            return
        lines = path.read_text().splitlines(keepends=True)
        if lines and not lines[-1].endswith("\n"):
            lines.pop()
        rows = [r for r in csv.DictReader(lines) if int(r["step"]) <= committed_step]
        self.fields = list(rows[0].keys()) if rows else None
        with atomic_write(path, "w", newline="") as f:
            if self.fields:
                w = csv.DictWriter(f, fieldnames=self.fields)
                w.writeheader()
                w.writerows(rows)

    def write(self, row: dict[str, float | int]) -> None:
        new = self.fields is None
        if new:
            self.fields = list(row)
        with self.path.open("a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=self.fields, extrasaction="ignore")
            if new:
                w.writeheader()
            w.writerow(row)

    def sync(self) -> None:
        """Flush the rows written so far to the disk (the OS may hold them in memory)."""
        if self.path.exists():
            with self.path.open("rb") as f:
                os.fsync(f.fileno())
