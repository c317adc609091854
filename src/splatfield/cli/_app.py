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
# Messages print verbatim (no markup: file names may hold brackets) and each on one line however long (soft
# wrap), so that logs and tests see every message whole.
console = Console(stderr=True, soft_wrap=True, markup=False)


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


def _load(path: Path, spz_frame: SpzFrame = SpzFrame.rdf):
    from .. import load
    from ..io import detect_format

    fmt = detect_format(path) if path.exists() else None  # a missing file is left to `load`, which names it
    return load(path, **({"frame": spz_frame.value} if fmt == "spz" else {}))


def _check_destination(dst: Path) -> str:
    """The format of output file ``dst``, once checked that it can be written (a known extension, an existing
    folder): commands check before they do their work, so that a wrong path fails at once."""
    from ..io.dispatch import output_format

    fmt = output_format(dst)
    if not dst.parent.is_dir():
        raise FileNotFoundError(f"cannot write {dst}: folder {dst.parent} does not exist")
    return fmt


def _save(splats, dst: Path, spz_frame: SpzFrame = SpzFrame.rdf, **spz_options: Any) -> str:
    """Write ``splats`` to ``dst`` (format from its name); a description of what the file now holds."""
    from .. import save
    from ..io import file_info

    fmt = _check_destination(dst)
    save(splats, dst, **({"frame": spz_frame.value, **spz_options} if fmt == "spz" else {}))
    return str(file_info(dst, fmt))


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
    # `not 0 <= v <= 1` is also true for NaN
    if len(vals) != 3 or any(not 0 <= v <= 1 for v in vals):
        raise typer.BadParameter(f"background must be three comma-separated numbers in [0, 1] such as 0,0,0; "
                                 f"got {text!r}")
    return vals  # type: ignore[return-value]
