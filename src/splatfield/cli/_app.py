"""The typer application, console and the options and helpers that every command module shares."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

app = typer.Typer(
    name="splatfield",
    help="Read, convert, render and compare 3D Gaussian Splatting scenes. "
    "Add --debug anywhere to see the full traceback of an internal error.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode="rich",
)
console = Console(stderr=True)


class SpzFrame(str, Enum):
    rdf = "rdf"
    as_stored = "as_stored"


SpzFrameOption = Annotated[
    SpzFrame,
    typer.Option(
        "--spz-frame",
        help="How .spz files map to our (PLY, RDF) frame: 'rdf' converts from SPZ's RUB frame (the spec); "
        "'as_stored' keeps coordinates as stored (@playcanvas/splat-transform 3.7 convention).",
    ),
]


CamerasOption = Annotated[
    Path | None,
    typer.Option(help="Camera file: splatfield JSON (as `render` writes), NeRF transforms.json or a COLMAP model."),
]


def _progress() -> Progress:
    return Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
        console=console, transient=True, disable=not console.is_terminal,
    )


def _format_options(path: Path, spz_frame: SpzFrame) -> dict[str, Any]:
    from ..io import detect_format, format_from_name

    fmt = detect_format(path) if path.exists() else format_from_name(path)
    return {"frame": spz_frame.value} if fmt == "spz" else {}


def _load(path: Path, spz_frame: SpzFrame = SpzFrame.rdf):
    from .. import load

    return load(path, **_format_options(path, spz_frame))


def _cameras(splats, cameras: Path | None, views: int, width: int, height: int):
    from ..io.cameras import load_cameras
    from ..orbit import orbit_cameras

    if cameras is not None:
        return load_cameras(cameras)
    return orbit_cameras(splats, views, width, height)


def _background(text: str) -> tuple[float, float, float]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 3:
        raise typer.BadParameter(f"background must be three comma-separated numbers such as 0,0,0; got {text!r}")
    return vals  # type: ignore[return-value]
