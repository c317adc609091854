"""`splatfield edit`: merge scenes and apply ordered actions, like splat-transform; the library twin is
:func:`splatfield.edit.apply_actions`.

The actions come from :data:`splatfield.edit.ACTIONS` (options, values and help alike). click gives repeated
options to a command grouped by name, which loses their order, so the command takes its files and actions
as extra arguments and reads them here, in the order they were typed.
"""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Annotated, Any

import typer

from ..edit.actions import ACTIONS, ActionResult, check_actions
from ._app import SpzFrame, SpzFrameOption, _check_destination, _load, _progress, _save, app, console


class Frame(str, Enum):
    ply = "ply"
    playcanvas = "playcanvas"


def _actions_help() -> str:
    lines = [f"[bold]--{spec.name}{' ' + spec.metavar if spec.metavar else ''}[/bold]: {spec.help}"
             for spec in ACTIONS.values()]
    return "Actions, applied in the order given (each may repeat):\n\n" + "\n\n".join(lines)


def parse_edit_arguments(args: list[str]) -> tuple[list[str], list[tuple[str, Any]]]:
    """(files, actions) from ``IN [IN2 ...] OUT [--action [VALUE] ...]`` tokens; ValueError if malformed."""
    files: list[str] = []
    actions: list[tuple[str, Any]] = []
    i = 0
    while i < len(args):
        token = args[i]
        i += 1
        if token.startswith("--"):
            name, has_inline, inline = token[2:].partition("=")
            spec = ACTIONS.get(name)
            if spec is None:
                raise ValueError(f"no such option: --{name} (actions: {', '.join('--' + a for a in ACTIONS)})")
            if spec.metavar is None:
                if has_inline:
                    raise ValueError(f"--{name} takes no value, got {inline!r}")
                actions.append((name, None))
            elif has_inline:
                actions.append((name, inline))
            elif i < len(args):
                actions.append((name, args[i]))
                i += 1
            else:
                raise ValueError(f"--{name} needs a value: {spec.metavar}")
        elif token.startswith("-") and len(token) > 1:
            raise ValueError(f"no such option: {token} (actions are long options, e.g. --rotate, --translate)")
        elif actions:
            raise ValueError(f"unexpected argument {token!r} after the actions: files come first "
                             "(IN [IN2 ...] OUT, then the actions)")
        else:
            files.append(token)
    if len(files) < 2:
        raise ValueError("edit needs at least one input and one output file: IN [IN2 ...] OUT [actions]")
    return files, actions


_HELP = (
    "Merge IN [IN2 ...] into OUT, applying the actions in the order given.\n\n"
    "Several inputs are merged first (SH zero-padded to the highest degree, extras columns aligned). Each action "
    "prints its splat counts; the last line says what OUT holds. Coordinates and angles are in the file's own "
    "frame, the one `splatfield info` prints bounds in; --frame playcanvas takes a splat-transform command line "
    "verbatim. Expressions (--keep, --delete) compare "
    "attributes: opacity, scale_max, scale_min, volume, luminance, r, g, b, x, y, z, stored fields (opacity_raw, "
    "scale_0_raw, rot_0, f_rest_3, ...) and extras columns, with < <= > >= == !=, and, or, not and parentheses."
    "\n\nExample: [bold]splatfield edit scene.ply out.ply --rotate 0,0,180 --crop-box -2,-2,-2,2,2,2 "
    "--keep 'opacity > 0.05' --morton[/bold]"
)


@app.command(
    context_settings={"allow_extra_args": True, "ignore_unknown_options": True},
    options_metavar="IN [IN2 ...] OUT [--frame F] [ACTIONS]",
    help=_HELP,
    epilog=_actions_help(),
)
def edit(
    ctx: typer.Context,
    frame: Annotated[Frame, typer.Option(
        help="Frame of the actions' coordinates and angles: 'ply' is the file's own, as `splatfield info` "
        "prints bounds; 'playcanvas' takes a splat-transform command line verbatim (splat-transform reads "
        "coordinates in PlayCanvas's frame: the PLY scene turned 180 degrees about z, x left, y up).",
    )] = Frame.ply,
    spz_frame: SpzFrameOption = SpzFrame.rdf,
) -> None:
    """Merge the inputs into OUT, applying the actions in the order given (the --help text is ``_HELP``)."""
    from ..edit.actions import apply_actions
    from ..edit.merge import merge

    files, actions = parse_edit_arguments(list(ctx.args))
    check_actions(actions)  # bad actions fail before any file is read
    dst = Path(files[-1])
    _check_destination(dst)
    scenes = [_load(Path(f), spz_frame) for f in files[:-1]]
    splats = merge(scenes) if len(scenes) > 1 else scenes[0]
    if len(scenes) > 1:
        console.print(f"merged {len(scenes)} scenes: {len(splats):,} splats")
    with _progress() as progress:
        task = progress.add_task("editing", total=len(actions))

        def report(result: ActionResult) -> None:
            value = "" if result.value is None else f" {result.value}"
            note = f" ({result.note})" if result.note else ""
            console.print(f"--{result.name}{value}: {result.before:,} -> {result.after:,} splats{note}")
            progress.advance(task)

        splats = apply_actions(splats, actions, frame=frame.value, on_action=report)
    console.print(f"wrote {dst}: {_save(splats, dst, spz_frame)}")
