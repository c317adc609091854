"""The console-script entry point: every command registered, then the error rule of :mod:`._run`."""

from __future__ import annotations

import sys

from . import _commands  # noqa: F401  (registers the commands)
from . import batch as _batch  # noqa: F401  (registers `batch`)
from ._run import run


def main(argv: list[str] | None = None) -> int:
    """Run the command line on ``argv`` (default ``sys.argv[1:]``) and return the exit status."""
    return run(sys.argv[1:] if argv is None else argv)
