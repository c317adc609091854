"""`splatfield collide`: whether two scenes collide, by how much, and where (`splatfield.edit.collide`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from ._app import SpzFrame, SpzFrameOption, _load, _progress, app


@app.command("collide")
def collide_command(
    a: Annotated[Path, typer.Argument(help="A splat file.")],
    b: Annotated[Path, typer.Argument(help="Another splat file, in the same frame.")],
    k: Annotated[float | None, typer.Option(
        "--k", help="Each Gaussian's extent is its k-sigma ellipsoid (default 2, what reads as surface; 3 is "
        "all a rasteriser draws).", show_default=False)] = None,
    min_opacity: Annotated[float | None, typer.Option(
        "--min-opacity", help="Ignore Gaussians at or below this opacity: haze, floaters (default 0.1).",
        show_default=False)] = None,
    tolerance: Annotated[float | None, typer.Option(
        help="Margin within which the scenes count as touching, in scene units (default: 1e-3 of the scene "
        "size).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    spz_frame: SpzFrameOption = SpzFrame.rdf,
) -> None:
    """Whether two scenes collide: the signed margin between the convex hulls of their significant extents
    (distance when apart, minus the penetration depth when they overlap) and the Gaussians in contact.

    Example: [bold]splatfield collide chair.ply table.ply --json[/bold]
    """
    from ..edit.collide import collide

    options = {name: value for name, value in (("k", k), ("min_opacity", min_opacity)) if value is not None}
    sa, sb = _load(a, spz_frame), _load(b, spz_frame)
    with _progress() as progress:
        task = progress.add_task("contacts", total=None)
        result = collide(sa, sb, tolerance=tolerance, **options,
                         on_progress=lambda done, total: progress.update(task, completed=done, total=total))
    summary = result.to_dict()
    if as_json:
        print(json.dumps({**summary, "a": str(a), "b": str(b)}, indent=1))
        return
    fmt3 = lambda v: "(" + ", ".join(f"{x:.4g}" for x in v) + ")"  # noqa: E731
    table = Table(title=f"{a.name} vs {b.name}: {result.verdict}", show_header=False)
    table.add_row("intersect", "yes" if result.intersect else "no")
    what = "distance" if result.margin > 0 else "penetration depth"
    table.add_row("margin", f"{result.margin:.6g} ({what} {abs(result.margin):.6g} along {fmt3(result.direction)})")
    table.add_row("contacts", f"{result.contacts:,} pairs: {result.contacts_a:,} splats of A, "
                              f"{result.contacts_b:,} of B")
    if result.contact_box is not None:
        table.add_row("contact box", f"{fmt3(result.contact_box[0])} .. {fmt3(result.contact_box[1])}")
    table.add_row("significant", f"{result.significant_a:,} of {len(sa):,} (A), {result.significant_b:,} of "
                                 f"{len(sb):,} (B): opacity > {result.min_opacity:g}, {result.k:g}-sigma extents")
    table.add_row("hull vertices", f"{len(result.hull_a):,} (A), {len(result.hull_b):,} (B)")
    Console().print(table)
