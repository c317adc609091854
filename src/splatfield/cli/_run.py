"""The error rule of every command line run (`splatfield ...` and each scene of `splatfield batch`).

- a ``SplatfieldError`` (a condition of the data or of a file) and missing / unreadable files: the
  message on one line, exit status 1;
- ``ValueError`` / ``TypeError`` that a library function raises for a bad argument, and click's own
  usage errors (an unknown option, a bad value): a usage error on one line, exit status 2;
- anything else is a bug: ``internal error: ...`` on one line plus the file the traceback was written
  to (``--debug`` prints it instead), exit status 1. A raw traceback never reaches the user.

Warnings (for example a writer's :class:`~splatfield.errors.DataLossWarning`) are printed on one line each.
"""

from __future__ import annotations

import sys
import tempfile
import traceback
import warnings

import typer
from rich.markup import escape

from ..errors import SplatfieldError, one_line
from ._app import app, console

EXIT_ERROR = 1
EXIT_USAGE = 2
_FILE_ERRORS = (FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError, FileExistsError)
# click's exception classes, taken from the one typer exports (typer vendors click in newer versions and
# depends on it in older ones, so neither import path works for every version).
_CLICK_EXCEPTION = next(c for c in typer.BadParameter.__mro__ if c.__name__ == "ClickException")
_USAGE_ERROR = next(c for c in typer.BadParameter.__mro__ if c.__name__ == "UsageError")


def _write_traceback(e: BaseException) -> str:
    with tempfile.NamedTemporaryFile("w", prefix="splatfield-traceback-", suffix=".txt", delete=False) as f:
        traceback.print_exception(type(e), e, e.__traceback__, file=f)
        return f.name


def _say(label: str, style: str, text: str) -> None:
    # the text is escaped: file names and messages may hold brackets that rich would take for markup
    console.print(f"[{style}]{label}:[/{style}] {escape(text)}", markup=True, highlight=False)


def _show_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                  file: object = None, line: str | None = None) -> None:
    _say("warning", "yellow", one_line(message))


def _click_error(e: Exception) -> int:
    """Print click's error on one line; its exit status."""
    message = " ".join(e.format_message().split())
    if not isinstance(e, _USAGE_ERROR):
        _say("error", "red", message or type(e).__name__)
    elif message:  # empty when the command got no arguments and typer printed its help instead
        command = e.ctx.command_path if e.ctx is not None else "splatfield"
        _say("usage error", "red", f"{message} (see '{command} --help')")
    return e.exit_code


def run(argv: list[str]) -> int:
    """Run the command line on ``argv`` (the commands registered on ``app`` by then) -> the exit status."""
    args = list(argv)
    debug = "--debug" in args
    args = [a for a in args if a != "--debug"]
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        return _run(args, debug)


def _run(args: list[str], debug: bool) -> int:
    try:
        # not standalone: click's errors come here, to be printed by the rule above, and exits return codes
        status = app(args=args, prog_name="splatfield", standalone_mode=False)
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else (0 if e.code is None else EXIT_ERROR)
    except _CLICK_EXCEPTION as e:
        return _click_error(e)
    except typer.Abort:
        _say("error", "red", "aborted")
        return EXIT_ERROR
    except (SplatfieldError, *_FILE_ERRORS) as e:
        _say("error", "red", one_line(e))
        return EXIT_ERROR
    except (ValueError, TypeError) as e:
        _say("usage error", "red", one_line(e))
        return EXIT_USAGE
    except Exception as e:  # noqa: BLE001  (the last-resort handler: every other exception is a bug)
        if debug:
            traceback.print_exception(type(e), e, e.__traceback__, file=sys.stderr)
        where = "printed above" if debug else f"written to {_write_traceback(e)}; rerun with --debug to print it"
        _say("internal error", "red", f"{type(e).__name__}: {one_line(e)} (traceback {where})")
        return EXIT_ERROR
    return status if isinstance(status, int) else 0
