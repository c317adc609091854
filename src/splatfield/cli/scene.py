"""Scene commands: info, convert, render, compare, example."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from ._app import (
    CamerasOption,
    SpzFrame,
    SpzFrameOption,
    _background,
    _cameras,
    _check_destination,
    _load,
    _progress,
    _save,
    app,
    console,
)


@app.command()
def info(
    file: Annotated[Path, typer.Argument(help="A splat file (.ply, .compressed.ply, .spz, .splat, .sog, meta.json).")],
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    spz_frame: SpzFrameOption = SpzFrame.rdf,
) -> None:
    """Count, SH degree, format, bounds and opacity / scale statistics of a scene (PLY and SPZ scenes are read a
    chunk at a time).

    Example: [bold]splatfield info scene.ply --json[/bold]
    """
    from ..io import detect_format
    from ..summary import summarize_file

    if not file.exists():
        raise FileNotFoundError(f"no such file: {file}")
    fmt = detect_format(file)
    summary = summarize_file(file, fmt, **({"frame": spz_frame.value} if fmt == "spz" else {}))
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
    spz_fractional_bits: Annotated[int | None, typer.Option(
        "--spz-fractional-bits", min=0, max=23,
        help="Fraction bits of .spz positions (24-bit fixed point: steps of 2^-N within +-2^(23-N)); default 12, "
        "or fewer for scenes reaching beyond +-2048.")] = None,
    chunk_size: Annotated[int, typer.Option(
        "--chunk-size", help="Splats per chunk when both formats stream (memory grows with it).")] = 1 << 20,
) -> None:
    """Convert between splat formats (.ply, .compressed.ply, .spz, .splat, .sog or a SOG folder's meta.json).

    PLY, compressed PLY and SPZ convert among themselves a chunk of splats at a time, so scenes larger than
    memory convert too; the other formats are read and written whole. The summary line describes what the
    output file holds (a .splat file, for one, keeps SH degree 0 only).

    Example: [bold]splatfield convert scene.ply scene.spz --sh-degree 2[/bold]
    """
    from ..io import detect_format
    from ..io.streaming import convert as convert_file

    if sh_degree is not None and not 0 <= sh_degree <= 3:
        raise typer.BadParameter(f"--sh-degree must be 0..3, got {sh_degree}")
    dst_format = _check_destination(dst)
    if dst_format != "spz" and spz_fractional_bits is not None:
        raise typer.BadParameter(f"--spz-fractional-bits applies to .spz output, not {dst.name}")
    if chunk_size < 256:
        raise typer.BadParameter(f"--chunk-size must be at least 256, got {chunk_size}")
    src_format = detect_format(src) if src.exists() else None
    read_options = {"frame": spz_frame.value} if src_format == "spz" else {}
    write_options = {"frame": spz_frame.value} if dst_format == "spz" else {}
    if spz_fractional_bits is not None:
        write_options["fractional_bits"] = spz_fractional_bits
    with _progress() as progress:
        task = progress.add_task("converting", total=None)
        info = convert_file(src, dst, sh_degree, chunk_size, read_options, write_options,
                            progress=lambda done, total: progress.update(task, completed=done, total=total))
    console.print(f"wrote {dst}: {info}")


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
    labels: Annotated[bool, typer.Option(
        "--labels", help="Also write each view's label image (labels/<image name>.png, the values of the scene's "
        "'label' column, background 0: usable as `segment --masks`), overlay_NNN.png (the labels' colours over "
        "the render) and labels_sheet.png.")] = False,
    spz_frame: SpzFrameOption = SpzFrame.rdf,
) -> None:
    """Render a scene to PNGs, with the cameras used (cameras.json) and a contact sheet.

    Example: [bold]splatfield render scene.ply --out renders/ --views 12 --width 1280 --height 720[/bold]
    """
    from ..views import render_views

    bg = _background(background)
    splats = _load(file, spz_frame)
    if labels and "label" not in splats.extras:
        raise typer.BadParameter(f"--labels needs a scene with a 'label' column; {file} has "
                                 f"{', '.join(sorted(splats.extras)) or 'no extra columns'} (see `splatfield segment`)")
    cams = _cameras(splats, cameras, views, width, height)
    with _progress() as progress:
        task = progress.add_task("rendering", total=len(cams))
        render_views(splats, cams, out, bg, antialiased, on_view=lambda _: progress.advance(task))
        if labels:
            from ..segment.label_views import write_label_views

            task = progress.add_task("labels", total=len(cams))
            write_label_views(splats, cams, out, bg, on_view=lambda _: progress.advance(task))
    extra = ", labels/, overlay_*.png and labels_sheet.png" if labels else " and contact_sheet.png"
    console.print(f"wrote {len(cams)} views, cameras.json{', contact_sheet.png' if labels else ''}{extra} to {out}")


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
        from ..io.cameras import save_cameras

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
    from ..example import example_scene

    if not 0 <= sh_degree <= 3:
        raise typer.BadParameter(f"--sh-degree must be 0..3, got {sh_degree}")
    out.parent.mkdir(parents=True, exist_ok=True)
    splats = example_scene(sh_degree, seed)
    console.print(f"wrote {out}: {_save(splats, out)}")
