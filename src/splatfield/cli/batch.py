"""`splatfield batch OP INPUTS... --out DIR`: any per-scene command over many scenes, locally or on Ray."""

from __future__ import annotations

import io
import shlex
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from ..errors import SplatfieldError
from ._app import _progress, app, console


class BatchOp(str, Enum):
    convert = "convert"
    compress = "compress"
    encode = "encode"
    decode = "decode"
    reconstruct = "reconstruct"
    info = "info"
    edit = "edit"
    segment = "segment"
    eval = "eval"


class Engine(str, Enum):
    local = "local"
    ray = "ray"


# op -> (command words, prints JSON that becomes the output file, default output extension or None to keep)
_COMMANDS: dict[str, tuple[tuple[str, ...], bool, str | None]] = {
    "convert": (("convert",), False, None),
    "compress": (("compress",), False, ".sfz"),
    "encode": (("encode",), False, ".latents.npz"),
    "decode": (("decode",), False, ".ply"),
    "reconstruct": (("reconstruct",), False, None),
    "info": (("info",), True, ".json"),
    "edit": (("edit",), False, None),
    "segment": (("segment",), False, None),
    "eval": (("vae", "eval"), True, ".json"),
}
_LABELS = ("internal error: ", "usage error: ", "error: ")
_SPLITTING = ("encode", "reconstruct")  # the commands that take --splats START:STOP


class BatchCommandError(SplatfieldError):
    """The command of one scene of a batch failed; the message is the command's own one-line error."""


@dataclass(frozen=True)
class CommandOp:
    """One scene's run of a splatfield command, in the worker's own process: ``splatfield WORDS IN OUT ARGS``
    (commands that print JSON: ``splatfield WORDS IN ARGS --json``, the JSON written to OUT atomically)."""

    words: tuple[str, ...]
    args: tuple[str, ...]
    json_output: bool
    splits: bool = False  # takes a range of splats (``--splats START:STOP``): huge scenes run in parts
    preload: tuple[str, ...] = ("splatfield.cli._commands", "splatfield.cli._run")

    @property
    def write_options(self) -> dict:
        """How the parts of a split scene are written into its output: the command's own ``--spz-frame``."""
        args = list(self.args)
        for i, arg in enumerate(args):
            if arg.startswith("--spz-frame="):
                return {"frame": arg.split("=", 1)[1]}
            if arg == "--spz-frame" and i + 1 < len(args):
                return {"frame": args[i + 1]}
        return {}

    def __call__(self, src: str, dst: str, part: tuple[int, int] | None = None) -> None:
        from .._atomic import atomic_write
        from . import _commands  # noqa: F401  (registers the commands this runs)
        from ._run import run

        out, err = io.StringIO(), io.StringIO()
        argv = [*self.words, src, *([] if self.json_output else [dst]), *self.args,
                *(["--json"] if self.json_output else [])]
        if part is not None:
            argv += ["--splats", f"{part[0]}:{part[1]}"]
        with redirect_stdout(out), redirect_stderr(err):
            status = run(argv)
        if status != 0:
            lines = [line for line in err.getvalue().splitlines() if line.startswith(_LABELS)]
            message = lines[-1] if lines else f"exit status {status}"
            for label in _LABELS:
                message = message.removeprefix(label)
            raise BatchCommandError(message)
        if self.json_output:
            with atomic_write(dst, "w") as f:
                f.write(out.getvalue())


def command_op(op: str, op_args: str = "") -> tuple[CommandOp, str | None]:
    """The operation of ``splatfield batch OP --op-args ARGS`` and its default output extension."""
    words, json_output, extension = _COMMANDS[op]
    return CommandOp(words, tuple(shlex.split(op_args)), json_output, splits=op in _SPLITTING), extension


@app.command()
def batch(
    op: Annotated[BatchOp, typer.Argument(help="The per-scene command to run.")],
    inputs: Annotated[list[Path], typer.Argument(help="Scene files, folders (searched recursively) and globs.")],
    out: Annotated[Path, typer.Option("--out", help="Output folder: outputs mirror the input names; "
                                      "manifest.jsonl records each task.")],
    engine: Annotated[Engine, typer.Option(help="local: a process pool; ray: one Ray task per scene.")]
    = Engine.local,
    address: Annotated[str | None, typer.Option(help="An existing Ray cluster (ray://host:port or auto); "
                                                "default: start a local Ray instance and stop it after.")] = None,
    workers: Annotated[int | None, typer.Option(min=1, help="Tasks at a time (default: one per core).")] = None,
    op_args: Annotated[str, typer.Option("--op-args", help="Options of the command, as you would type them "
                                         "after `splatfield OP IN OUT`, e.g. '--sh-degree 2'.")] = "",
    ext: Annotated[str | None, typer.Option(help="Output extension, e.g. .spz (needed by convert); default: "
                                            "the command's (.sfz, .latents.npz, .json) or the input's.")] = None,
    split: Annotated[int, typer.Option(min=0, help="encode / reconstruct: scenes of more splats than this run "
                                       "as parts of this many (one task each, assembled in order); 0: never.")]
    = 1 << 22,
) -> None:
    """Run one command over many scenes; resumable (finished scenes are skipped on a rerun), one failure never
    stops the others (exit status 1 at the end if any failed).

    Example: [bold]splatfield batch convert scenes/ --out spz/ --ext .spz --engine ray[/bold]
    """
    from ..batch import run_batch

    if op == BatchOp.convert and ext is None:
        raise typer.BadParameter("convert needs --ext, the output format's extension (e.g. .spz)")
    if ext is not None and not ext.startswith("."):
        ext = "." + ext
    operation, default_ext = command_op(op.value, op_args)
    with _progress() as progress:
        task = progress.add_task(f"{op.value}", total=None)

        def started(to_run: int, skipped: int) -> None:
            progress.update(task, total=to_run)
            if skipped:
                console.print(f"skipping {skipped} scene{'s' * (skipped != 1)} already done (see "
                              f"{out / 'manifest.jsonl'})")

        def finished(record) -> None:
            progress.advance(task)
            if not record.done:
                where = "" if record.input in (record.error or "") else f"{record.input}: "
                console.print(f"failed: {where}{record.error}")

        result = run_batch(operation, [str(p) for p in inputs], out, extension=ext or default_ext,
                           engine=engine.value, workers=workers, address=address, split=split or None,
                           on_start=started, on_record=finished)
    done = len(result.records) - len(result.failed)
    console.print(f"{done} done, {len(result.failed)} failed, {len(result.skipped)} skipped; "
                  f"manifest: {out / 'manifest.jsonl'}")
    if result.failed:
        raise typer.Exit(1)
