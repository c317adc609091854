"""The `splatfield` command line: a thin layer over the library.

Every command maps to a library call (``sf.load``, ``sf.save``, ``sf.render``,
``splatfield.compare.compare_scenes`` ...); errors that splatfield raises on purpose are printed
as one line without a traceback and exit with status 1.
"""

from __future__ import annotations

import json
from enum import Enum
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from ..errors import SplatfieldError

app = typer.Typer(
    name="splatfield",
    help="Read, convert, render and compare 3D Gaussian Splatting scenes.",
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
    from ..camera import load_cameras, orbit_cameras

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


# ---------------------------------------------------------------------- commands
@app.command()
def info(
    file: Annotated[Path, typer.Argument(help="A splat file (.ply, .compressed.ply, .spz, .splat).")],
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    spz_frame: SpzFrameOption = SpzFrame.rdf,
) -> None:
    """Count, SH degree, format, bounds and opacity / scale statistics of a scene.

    Example: [bold]splatfield info scene.ply --json[/bold]
    """
    from ..io import detect_format
    from ..summary import summarize

    splats = _load(file, spz_frame)
    summary = summarize(splats, detect_format(file))
    summary["file"] = str(file)
    summary["file_bytes"] = file.stat().st_size
    if as_json:
        print(json.dumps(summary, indent=1))
        return
    table = Table(title=str(file), show_header=False)
    table.add_row("format", str(summary["format"]))
    table.add_row("splats", f"{summary['count']:,}")
    table.add_row("SH degree", str(summary["sh_degree"]))
    table.add_row("file size", f"{summary['file_bytes'] / 1e6:.2f} MB")
    if summary["count"]:
        b = summary["bounds"]
        fmt3 = lambda v: "(" + ", ".join(f"{x:.3g}" for x in v) + ")"  # noqa: E731
        table.add_row("bounds", f"{fmt3(b['min'])} .. {fmt3(b['max'])}")
        table.add_row("robust bounds (2-98%)", f"{fmt3(b['robust_min'])} .. {fmt3(b['robust_max'])}")
        o, s = summary["opacity"], summary["scale"]
        table.add_row("opacity min / median / max", f"{o['min']:.3g} / {o['median']:.3g} / {o['max']:.3g}")
        table.add_row("largest scale min / median / max", f"{s['min']:.3g} / {s['median']:.3g} / {s['max']:.3g}")
    Console().print(table)


@app.command()
def convert(
    src: Annotated[Path, typer.Argument(help="Input splat file.")],
    dst: Annotated[Path, typer.Argument(help="Output file; the format comes from its extension.")],
    sh_degree: Annotated[int | None, typer.Option(help="Truncate or zero-pad SH to this degree (0-3).")] = None,
    spz_frame: SpzFrameOption = SpzFrame.rdf,
) -> None:
    """Convert between splat formats (.ply, .compressed.ply, .spz, .splat).

    Example: [bold]splatfield convert scene.ply scene.spz --sh-degree 2[/bold]
    """
    from .. import save

    splats = _load(src, spz_frame)
    if sh_degree is not None:
        if not 0 <= sh_degree <= 3:
            raise typer.BadParameter(f"--sh-degree must be 0..3, got {sh_degree}")
        splats = splats.with_sh_degree(sh_degree)
    save(splats, dst, **_format_options(dst, spz_frame))
    console.print(f"wrote {dst} ({len(splats):,} splats, SH degree {splats.sh_degree})")


@app.command()
def render(
    file: Annotated[Path, typer.Argument(help="A splat file.")],
    out: Annotated[Path, typer.Option("--out", help="Output folder (created).")],
    views: Annotated[int, typer.Option(help="Number of orbit views (ignored with --cameras).")] = 8,
    width: Annotated[int, typer.Option(help="Image width for orbit views.")] = 640,
    height: Annotated[int, typer.Option(help="Image height for orbit views.")] = 480,
    cameras: CamerasOption = None,
    background: Annotated[str, typer.Option(help="Background colour r,g,b in [0,1].")] = "0,0,0",
    antialiased: Annotated[bool, typer.Option(help="Mip-Splatting style antialiasing.")] = False,
    spz_frame: SpzFrameOption = SpzFrame.rdf,
) -> None:
    """Render a scene to PNGs, with the cameras used (cameras.json) and a contact sheet.

    Example: [bold]splatfield render scene.ply --out renders/ --views 12 --width 1280 --height 720[/bold]
    """
    import torch

    from ..camera import save_cameras
    from ..imageio import contact_sheet, save_image
    from ..render import render as render_fn

    bg = _background(background)
    splats = _load(file, spz_frame)
    cams = _cameras(splats, cameras, views, width, height)
    out.mkdir(parents=True, exist_ok=True)
    images = []
    with _progress() as progress:
        task = progress.add_task("rendering", total=len(cams))
        for i, cam in enumerate(cams):
            with torch.no_grad():
                rgb = render_fn(splats, cam, background=bg, antialiased=antialiased).rgb
            name = f"view_{i:03d}.png"
            save_image(rgb, out / name)
            images.append(rgb)
            progress.advance(task)
    save_cameras(cams, out / "cameras.json")
    save_image(contact_sheet(images, [c.name or f"view_{i}" for i, c in enumerate(cams)]), out / "contact_sheet.png")
    console.print(f"wrote {len(cams)} views, cameras.json and contact_sheet.png to {out}")


@app.command()
def compare(
    a: Annotated[Path, typer.Argument(help="Reference scene.")],
    b: Annotated[Path, typer.Argument(help="Scene to compare against the reference.")],
    views: Annotated[int, typer.Option(help="Number of orbit views, framed on A (ignored with --cameras).")] = 8,
    width: Annotated[int, typer.Option(help="Image width for orbit views.")] = 640,
    height: Annotated[int, typer.Option(help="Image height for orbit views.")] = 480,
    cameras: CamerasOption = None,
    background: Annotated[str, typer.Option(help="Background colour r,g,b in [0,1].")] = "0,0,0",
    out: Annotated[Path | None, typer.Option(help="Also write A | B | error-map images here.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print {psnr, ssim, lpips, views} as JSON.")] = False,
    spz_frame: SpzFrameOption = SpzFrame.rdf,
) -> None:
    """Render two scenes from the same cameras; report PSNR, SSIM and LPIPS per view and their means.

    Example: [bold]splatfield compare original.ply compressed.spz --views 8 --json[/bold]
    """
    from ..compare import compare_scenes
    from ..imageio import contact_sheet, error_map, save_image

    bg = _background(background)
    sa, sb = _load(a, spz_frame), _load(b, spz_frame)
    cams = _cameras(sa, cameras, views, width, height)
    with _progress() as progress:
        task = progress.add_task("comparing", total=len(cams))
        result = compare_scenes(sa, sb, cams, bg, keep_renders=out is not None,
                                on_view=lambda _: progress.advance(task))
    if out is not None:
        from ..camera import save_cameras

        out.mkdir(parents=True, exist_ok=True)
        for i, (ia, ib) in enumerate(zip(result.renders_a, result.renders_b, strict=True)):
            save_image(contact_sheet([ia, ib, error_map(ia, ib)], ["A", "B", "|A-B|"], columns=3,
                                     max_tile_width=ia.shape[1]), out / f"compare_{i:03d}.png")
        save_cameras(cams, out / "cameras.json")
    if as_json:
        print(json.dumps(result.to_dict(), indent=1))
        return
    table = Table(title=f"{a.name} vs {b.name}")
    for col in ("view", "PSNR (dB)", "SSIM", "LPIPS"):
        table.add_column(col, justify="right")
    for v in result.views:
        table.add_row(v["name"], f"{v['psnr']:.2f}", f"{v['ssim']:.4f}", f"{v['lpips']:.4f}")
    table.add_row("[bold]mean", f"[bold]{result.psnr:.2f}", f"[bold]{result.ssim:.4f}", f"[bold]{result.lpips:.4f}")
    Console().print(table)


@app.command()
def example(
    out: Annotated[Path, typer.Argument(help="Output splat file (any supported extension).")],
    sh_degree: Annotated[int, typer.Option(help="SH degree of the scene (0-3).")] = 3,
    seed: Annotated[int, typer.Option(help="Random seed.")] = 0,
) -> None:
    """Write the procedural demo scene: a striped torus knot, a checkered floor and glossy spheres.

    Example: [bold]splatfield example demo.ply[/bold]
    """
    from .. import save
    from ..example import example_scene

    if not 0 <= sh_degree <= 3:
        raise typer.BadParameter(f"--sh-degree must be 0..3, got {sh_degree}")
    out.parent.mkdir(parents=True, exist_ok=True)
    splats = example_scene(sh_degree, seed)
    save(splats, out)
    console.print(f"wrote {out} ({len(splats):,} splats, SH degree {sh_degree})")


def main(argv: list[str] | None = None) -> int:
    """Console-script entry point; returns the exit status (usage errors: 2, splatfield errors: 1)."""
    try:
        app(args=argv, standalone_mode=True)
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    except (SplatfieldError, FileNotFoundError, IsADirectoryError, PermissionError) as e:
        console.print(f"[red]error:[/red] {e}", highlight=False)
        return 1
    return 0


# sub-commands defined in their own modules register themselves on `app`
from . import latent as _latent  # noqa: E402, F401
from . import vae as _vae  # noqa: E402, F401
