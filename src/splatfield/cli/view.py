"""The viewer command: splatfield view."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from ._app import CamerasOption, _background, app, console


@app.command()
def view(
    scene: Annotated[Path, typer.Argument(help="A splat file (any format splatfield reads).")],
    scene2: Annotated[Path | None, typer.Argument(help="A second scene to compare with the first.")] = None,
    port: Annotated[int, typer.Option(min=0, max=65535, help="Port of the web server (0: any free one).")] = 8080,
    host: Annotated[str, typer.Option(help="Address to listen on; 0.0.0.0 lets other machines connect.")] = "127.0.0.1",
    cameras: CamerasOption = None,
    mode: Annotated[str, typer.Option(help="browser (WebGL splats) or reference (our renderer).")] = "browser",
    background: Annotated[str, typer.Option(help="Colour behind the splats: r,g,b in [0, 1].")] = "0,0,0",
) -> None:
    """Look at a scene (or compare two) in the browser: orbit / fly, viewpoints, SH colour, reference frames.

    Prints the address to open and runs until Ctrl-C.

    Example: [bold]splatfield view scene.ply scene.sfz --port 8080[/bold]
    """
    from ..viewer import view as start_viewer

    paths = [str(scene)] + ([str(scene2)] if scene2 is not None else [])
    console.print(f"loading {' and '.join(paths)} ...")
    viewer = start_viewer(paths, cameras=str(cameras) if cameras else None, host=host, port=port, mode=mode,
                          background=_background(background))
    console.print(f"viewer running at {viewer.url} (Ctrl-C stops it)")
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        console.print("stopping the viewer")
    finally:
        viewer.stop()


@app.command("export-html")
def export_html(
    scene: Annotated[Path, typer.Argument(help="A splat file (any format splatfield reads).")],
    out: Annotated[Path, typer.Argument(help="The HTML file to write.")],
    background: Annotated[str, typer.Option(help="Colour behind the splats: r,g,b in [0, 1].")] = "0,0,0",
) -> None:
    """Write a scene as one self-contained HTML page (viser's static viewer) to share: no server needed.

    Example: [bold]splatfield export-html scene.ply scene.html[/bold]
    """
    from ..viewer import export_html as write_page
    from ._app import _load

    if not out.parent.is_dir():  # checked before the scene loads, so that a wrong path fails at once
        raise FileNotFoundError(f"cannot write {out}: folder {out.parent} does not exist")
    splats = _load(scene)
    size = write_page(splats, out, background=_background(background), name=scene.name)
    console.print(f"wrote {out} ({size / 1e6:.1f} MB, {len(splats):,} splats)")
