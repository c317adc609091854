"""The console-script entry point and its error rule.

- a ``SplatfieldError`` (a condition of the data or of a file) and missing / unreadable files: the
  message on one line, exit status 1;
- ``ValueError`` / ``TypeError`` that a library function raises for a bad argument, and click's own
  usage errors: a usage error, exit status 2;
- anything else is a bug: ``internal error: ...`` on one line plus the file the traceback was written
  to (``--debug`` prints it instead), exit status 1. A raw traceback never reaches the user.
"""

from __future__ import annotations

import sys
import tempfile
import traceback

from ..errors import SplatfieldError
from . import latent as _latent  # noqa: F401  (each command module registers its commands on `app`)
from . import scene as _scene  # noqa: F401
from . import vae as _vae  # noqa: F401
from ._app import app, console

EXIT_ERROR = 1
EXIT_USAGE = 2
_FILE_ERRORS = (FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError, FileExistsError)


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split())
    return text or type(e).__name__


def _write_traceback(e: BaseException) -> str:
    with tempfile.NamedTemporaryFile("w", prefix="splatfield-traceback-", suffix=".txt", delete=False) as f:
        traceback.print_exception(type(e), e, e.__traceback__, file=f)
        return f.name


def main(argv: list[str] | None = None) -> int:
    """Run the command line on ``argv`` (default ``sys.argv[1:]``) and return the exit status."""
    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args
    args = [a for a in args if a != "--debug"]
    try:
        app(args=args, prog_name="splatfield", standalone_mode=True)
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else (0 if e.code is None else EXIT_ERROR)
    except (SplatfieldError, *_FILE_ERRORS) as e:
        console.print(f"[red]error:[/red] {_one_line(e)}", highlight=False, markup=True, soft_wrap=True)
        return EXIT_ERROR
    except (ValueError, TypeError) as e:
        console.print(f"[red]usage error:[/red] {_one_line(e)}", highlight=False, soft_wrap=True)
        return EXIT_USAGE
    except Exception as e:  # noqa: BLE001  (the last-resort handler: every other exception is a bug)
        if debug:
            traceback.print_exception(type(e), e, e.__traceback__, file=sys.stderr)
        where = "printed above" if debug else f"written to {_write_traceback(e)}; rerun with --debug to print it"
        console.print(f"[red]internal error:[/red] {type(e).__name__}: {_one_line(e)} (traceback {where})",
                      highlight=False, soft_wrap=True)
        return EXIT_ERROR
    return 0
