"""Level-of-detail commands: `splatfield lod build`, `lod cut` and `lod decimate`."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from ._app import SpzFrame, SpzFrameOption, _check_destination, _load, _progress, _save, app, console

lod_app = typer.Typer(help="Level of detail: merge trees, view-dependent cuts and decimation (docs/LOD.md).",
                      no_args_is_help=True)
app.add_typer(lod_app, name="lod")


class TreeMethod(str, Enum):
    pairwise = "pairwise"
    kd = "kd"


def _check_tree_folder(folder: Path) -> None:
    """Fail before the work when ``folder`` cannot take a tree (the library checks again when it writes)."""
    from ..lod.store import INDEX

    if not (folder.parent if str(folder.parent) else Path(".")).is_dir():
        raise FileNotFoundError(f"cannot write {folder}: folder {folder.parent} does not exist")
    if folder.exists() and not (folder.is_dir() and (not any(folder.iterdir()) or (folder / INDEX).is_file())):
        raise FileExistsError(f"{folder} exists and is not a level-of-detail folder; choose another output folder")


@lod_app.command("build")
def build(
    src: Annotated[Path, typer.Argument(help="Input splat file.")],
    outdir: Annotated[Path, typer.Argument(help="Output folder (created; an earlier tree there is replaced).")],
    method: Annotated[TreeMethod, typer.Option(
        help="pairwise: progressive merging of nearest neighbours, cheapest first; kd: Hierarchical 3DGS's "
        "median-split tree.")] = TreeMethod.pairwise,
    spz_frame: SpzFrameOption = SpzFrame.rdf,
) -> None:
    """Build a scene's merge tree (every node a moment-matched Gaussian) into a folder that cuts stream from.

    Example: [bold]splatfield lod build scene.ply scene.lod[/bold]
    """
    from ..lod import build_tree, save_tree

    _check_tree_folder(outdir)
    splats = _load(src, spz_frame)
    with _progress() as progress:
        task = progress.add_task("merging", total=max(len(splats) - 1, 1))
        tree = build_tree(splats, method.value,
                          on_progress=lambda done, total: progress.update(task, completed=done, total=total))
        progress.update(task, description="writing")
        save_tree(tree, outdir)
    console.print(f"wrote {outdir}: a tree of {tree.num_nodes:,} nodes over {tree.num_leaves:,} splats "
                  f"(SH degree {tree.sh_degree})")


@lod_app.command("cut")
def cut(
    folder: Annotated[Path, typer.Argument(help="A folder written by `splatfield lod build`.")],
    dst: Annotated[Path, typer.Argument(help="Output splat file; the format comes from its extension.")],
    cameras: Annotated[Path, typer.Option(
        help="Camera file: splatfield JSON (as `render` writes), NeRF transforms.json or a COLMAP model.")],
    tau: Annotated[float, typer.Option(
        help="Target projected size in pixels: the coarsest nodes that look no larger than this in every "
        "camera (0: the full scene).")],
    cull: Annotated[bool, typer.Option(help="Keep coarse what no camera's view frustum contains.")] = False,
) -> None:
    """Write the view-dependent cut of a stored tree for the given cameras (only the visited nodes are read).

    Example: [bold]splatfield lod cut scene.lod near.ply --cameras cams.json --tau 4[/bold]
    """
    from ..io.cameras import load_cameras
    from ..lod import cut as cut_tree
    from ..lod import open_tree

    _check_destination(dst)
    if not tau >= 0:
        raise typer.BadParameter(f"--tau must be a number of pixels >= 0, got {tau}")
    cams = load_cameras(cameras)
    store = open_tree(folder)
    splats = cut_tree(store, cams, tau, cull)
    console.print(f"wrote {dst}: {_save(splats, dst)} ({len(splats):,} nodes of the tree's {store.num_nodes:,}; "
                  f"{store.num_leaves:,} leaves)")


@lod_app.command("decimate")
def decimate(
    src: Annotated[Path, typer.Argument(help="Input splat file.")],
    dst: Annotated[Path, typer.Argument(help="Output splat file; the format comes from its extension.")],
    count: Annotated[str, typer.Argument(help="Splats to keep: a count (50000) or a percentage (25%).")],
    finetune: Annotated[int, typer.Option(
        "--finetune", min=0, help="Steps of self-distillation against the original's renders after merging.")] = 0,
    spz_frame: SpzFrameOption = SpzFrame.rdf,
) -> None:
    """Reduce a scene to exactly COUNT splats by merging them (and optionally fine-tuning the result).

    Example: [bold]splatfield lod decimate scene.ply small.ply 25% --finetune 200[/bold]
    """
    from ..lod import decimate as decimate_splats
    from ..lod import target_count

    _check_destination(dst)
    splats = _load(src, spz_frame)
    n = target_count(count, len(splats))
    with _progress() as progress:
        task = progress.add_task("significance", total=None)

        def update(stage: str, done: int, total: int) -> None:
            progress.update(task, description=stage, completed=done, total=total)

        out = decimate_splats(splats, n, finetune_steps=finetune, on_progress=update)
    console.print(f"wrote {dst}: {_save(out, dst, spz_frame)} ({len(splats):,} -> {len(out):,} splats)")
