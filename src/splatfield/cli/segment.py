"""`splatfield segment`: per-splat labels from 2D masks of posed views (``splatfield.segment.lift``) or, without
masks, from k-means clusters (``splatfield.segment.cluster``)."""

from __future__ import annotations

import json
from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from ..segment.lift import DEFAULT_BACKGROUND_BIAS, DEFAULT_KNN, DEFAULT_MIN_CONTRIBUTION
from ._app import SpzFrame, SpzFrameOption, _check_destination, _load, _progress, _save, app, console


class Unseen(str, Enum):
    unknown = "unknown"
    nearest = "nearest"


def _features(text: str) -> tuple[str, ...]:
    from ..segment.cluster import FEATURES

    names = tuple(f.strip() for f in text.split(",") if f.strip())
    bad = [f for f in names if f not in FEATURES]
    if bad or not names:
        raise typer.BadParameter(f"--features takes a comma-separated list of {', '.join(FEATURES)}; got {text!r}")
    return names


@app.command()
def segment(
    scene: Annotated[Path, typer.Argument(help="A splat file.")],
    out: Annotated[Path, typer.Argument(help="Output splat file with extras 'label' (and 'label_confidence').")],
    masks: Annotated[Path | None, typer.Option(
        help="Folder of PNG label images (one integer label per pixel), named after the cameras' images "
        "(IMG_01.JPG -> IMG_01.png; views without a mask are not used) or, when none is, one per camera in "
        "the cameras' order.")] = None,
    cameras: Annotated[Path | None, typer.Option(
        help="The masks' cameras: splatfield JSON, NeRF transforms.json or a COLMAP model (with --masks).")] = None,
    clusters: Annotated[int | None, typer.Option(
        help="Without masks: this many k-means clusters of the --features.")] = None,
    features: Annotated[str, typer.Option(
        help="Features of --clusters: comma-separated latent (the SF-VAE's), position, colour, opacity, scale, "
        "theta.")] = "latent,position",
    model: Annotated[str | None, typer.Option(
        help="SF-VAE of the latent feature: shipped name or model file; default by the scene's SH degree.")] = None,
    split_components: Annotated[bool, typer.Option(
        "--split-components", help="Split each cluster into its parts connected in 3D.")] = False,
    background: Annotated[int, typer.Option(help="The masks' background label value.")] = 0,
    background_bias: Annotated[float, typer.Option(
        help="Weight of the background's votes (above 1: objects shrink to their confident core).")
    ] = DEFAULT_BACKGROUND_BIAS,
    min_contribution: Annotated[float, typer.Option(
        help="Splats with fewer votes (pixels' worth of alpha x T) get label -1.")] = DEFAULT_MIN_CONTRIBUTION,
    min_agreement: Annotated[float, typer.Option(
        help="Share of the views seeing a splat that its label must win (SAGD), else -1.")] = 0.0,
    knn: Annotated[int, typer.Option(
        help="3D outlier filter: a splat takes the label that most of its K nearest labelled splats hold "
        "(0: off).")] = DEFAULT_KNN,
    unseen: Annotated[Unseen, typer.Option(
        help="Label of splats no labelled pixel saw: unknown (-1) or the nearest labelled splat's.")] = Unseen.unknown,
    ignore: Annotated[int | None, typer.Option(help="Mask value of pixels that vote for nothing.")] = None,
    refine_boundaries: Annotated[bool, typer.Option(
        "--refine-boundaries", help="Split splats that straddle a label boundary in two (SAGD), then vote "
        "again (the output has more splats).")] = False,
    seed: Annotated[int, typer.Option(help="Seed of the k-means starts.")] = 0,
    as_json: Annotated[bool, typer.Option("--json", help="Print the label counts as JSON.")] = False,
    spz_frame: SpzFrameOption = SpzFrame.rdf,
) -> None:
    """Label every splat: lift 2D masks (contribution-weighted votes) or cluster without masks.

    Prints the number of splats per label (-1: unknown). Keep one object with
    [bold]splatfield edit OUT.ply OBJECT.ply --keep 'label==2'[/bold].

    Examples: [bold]splatfield segment scene.ply labelled.ply --masks masks/ --cameras cameras.json[/bold];
    [bold]splatfield segment scene.ply clusters.ply --clusters 6 --features latent,position[/bold]
    """
    if (masks is None) == (clusters is None):
        raise typer.BadParameter("give either --masks (with --cameras) or --clusters K")
    if masks is not None and cameras is None:
        raise typer.BadParameter("--masks needs --cameras (the posed views the masks were drawn on)")
    _check_destination(out)
    splats = _load(scene, spz_frame)
    info: dict = {"scene": str(scene), "splats": len(splats)}
    if masks is not None:
        from ..io.cameras import load_cameras
        from ..segment.lift import lift
        from ..segment.masks import load_label_maps

        cams = load_cameras(cameras)
        maps = load_label_maps(masks, cams)
        n_views = sum(m is not None for m in maps)
        with _progress() as progress:
            task = progress.add_task("lifting", total=len(cams) * (2 if refine_boundaries else 1))
            result = lift(splats, cams, maps, ignore=ignore, background=background, background_bias=background_bias,
                          min_contribution=min_contribution, min_agreement=min_agreement, knn=knn,
                          unseen=unseen.value, refine=refine_boundaries, on_view=lambda _: progress.advance(task))
        labelled = result.splats
        info.update(views=n_views, cameras=len(cams), split=result.n_split)
    else:
        from ..segment.cluster import cluster, connected_components

        names = _features(features)
        with _progress() as progress:
            progress.add_task("clustering", total=None)
            labels = cluster(splats, clusters, names, codec=model, seed=seed)
            if split_components:
                labels = connected_components(splats, labels)
        labelled = splats.with_extras(label=labels.to(splats.device).int())
        info.update(features=list(names), k=clusters, split_components=split_components)
    counts = _counts(labelled)
    info["labels"] = counts
    written = _save(labelled, out, spz_frame)
    if as_json:
        print(json.dumps(info, indent=1))
        return
    if masks is not None:
        console.print(f"lifted {info['views']} of {info['cameras']} views' masks"
                      + (f"; split {info['split']:,} boundary splats" if refine_boundaries else ""))
    for label, count in counts.items():
        name = "unknown" if int(label) < 0 else f"label {label}"
        console.print(f"{name}: {count:,} splats")
    console.print(f"wrote {out}: {written}")


def _counts(splats) -> dict[str, int]:
    import numpy as np

    values, counts = np.unique(splats.extras["label"].cpu().numpy(), return_counts=True)
    return {str(int(v)): int(c) for v, c in zip(values, counts, strict=True)}
