"""Benchmark: lifting 2D masks to per-splat labels, and mask-free clustering, on composites with known labels.

Composites: two or three scenes, each cropped to its core (the splats within its 2-98% centre box grown by a
quarter of its size on every side: a captured scene's far background and stray floaters are not part of the
object), scaled to a robust extent of 1 and laid along +x 0.7 apart (``edit.compose.side_by_side`` with a gap
of -0.3, so their x ranges overlap), every second one moved 1.1 back in z: from most orbit views one scene
stands partly in front of another. Each splat's label is its scene's index + 1; label 0 is the background.

Per composite:

* 12 orbit views (elevation 20 deg) at W x H give the ground-truth label maps (``render_labels`` of the
  composite with its true labels; background 0), degraded like real 2D masks: each object's mask warped by its
  own smooth random displacement field of up to 3 px per axis (the masks are then painted in label order, so
  overlaps are resolved wrongly where a warp pushes one object over another), 2% of the pixels set to a random
  other label, and in one random view one random visible object missing (its pixels background).
* ``lift`` with the library's defaults (and, as a second row, with ``refine=True``).
* Accuracy: share of the splats whose lifted label is their scene's, each splat weighted by its total alpha x T
  over the 12 views (bar >= 0.97). mIoU: 4 held-out orbit views (elevation 35 deg, azimuths between the
  lifting views'), ``render_labels`` of the lifted splats against that of the true labels, IoU per object label
  averaged over the objects (background excluded; bar >= 0.95).
* Clustering (``--cluster``): ``segment.cluster`` with k = the number of scenes on ``latent`` (the shipped
  SF-VAE), ``position`` and both; adjusted Rand index against the scene labels.

Validation composites (design and tuning: ``--sweep`` runs the parameter sweeps on the tuning seeds): generated
capture-like, tile-like and example scenes. Evaluation composites: the shared scenes, measured once, at the end,
and never used to choose anything. Speed (``--speed``): ``lift`` of biker.compressed.ply alone, 12 orbit views
at 640x480, the masks its own ``render_labels`` with labels from k-means on position (k = 3), degraded as above.
Times are wall times on a shared 2-core machine: upper bounds.

    .venv/bin/python benchmarks/bench_segment.py [--validation] [--evaluation] [--speed] [--cluster] [--sweep]
        [--width 640 --height 480] [--figure docs/segment]
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from validation_scenes import capture_like, tile_like

import splatfield as sf
from splatfield.edit.compose import side_by_side
from splatfield.edit.transform import translate
from splatfield.example import example_scene
from splatfield.imageio import contact_sheet, save_image
from splatfield.orbit import orbit_cameras, robust_bounds
from splatfield.render import render
from splatfield.segment import (
    adjusted_rand_index,
    cluster,
    connected_components,
    feature_blocks,
    feature_matrix,
    kmeans,
    lift,
    render_labels,
)
from splatfield.segment.overlay import label_colours, overlay

REPO = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("SPLATFIELD_DATA", REPO.parent / "shared" / "data")) / "scenes"
LIFT_VIEWS, HELD_OUT_VIEWS = 12, 4
SHIFT_PX, FLIP_SHARE = 3.0, 0.02
BAR_ACCURACY, BAR_MIOU, BAR_SECONDS = 0.97, 0.95, 30.0


# ----------------------------------------------------------------------------------------------- composites
def crop_core(s: sf.Splats, margin: float = 0.25) -> sf.Splats:
    """The splats within the 2-98% centre box grown by ``margin`` of its size on every side."""
    lo, hi = robust_bounds(s.means)
    ext = hi - lo
    lo_t = torch.as_tensor(lo - margin * ext, dtype=s.dtype)
    hi_t = torch.as_tensor(hi + margin * ext, dtype=s.dtype)
    return s[((s.means >= lo_t) & (s.means <= hi_t)).all(1)]


def composite(scenes: Sequence[sf.Splats], overlap: float = 0.3, depth: float = 1.1) -> tuple[sf.Splats, torch.Tensor]:
    """The scenes' cores side by side, overlapping in x by ``overlap``, every second one ``depth`` back in z;
    labels 1..K (scene index + 1)."""
    merged, index = side_by_side([crop_core(s).without_extras() for s in scenes], normalise=True, gap=-overlap)
    back = (index % 2 == 1).to(merged.dtype)[:, None] * torch.tensor([0.0, 0.0, depth], dtype=merged.dtype)
    merged = merged.replace(means=merged.means + back)
    return translate(merged, torch.zeros(3, dtype=merged.dtype)), index + 1


def cameras_for(scene: sf.Splats, width: int, height: int) -> tuple[list[sf.Camera], list[sf.Camera]]:
    lifting = orbit_cameras(scene, LIFT_VIEWS, width, height, elevation_degrees=20.0)
    held_out = orbit_cameras(scene, HELD_OUT_VIEWS, width, height, elevation_degrees=35.0,
                             azimuth_degrees=180.0 / LIFT_VIEWS)
    return lifting, held_out


def truth_maps(scene: sf.Splats, truth: torch.Tensor, cameras: Sequence[sf.Camera]) -> list[np.ndarray]:
    """Ground-truth label maps: ``render_labels`` with the true labels, background (-1) as 0."""
    return [np.maximum(render_labels(scene, c, truth).numpy(), 0) for c in cameras]


# ----------------------------------------------------------------------------------------------- mask noise
def smooth_field(height: int, width: int, rng: np.random.Generator, cell: int = 48) -> np.ndarray:
    """(2, H, W) smooth random displacements in [-1, 1] per axis (bilinear value noise on a ``cell``-px grid),
    scaled so that each axis reaches +-1 somewhere."""
    gh, gw = height // cell + 2, width // cell + 2
    grid = rng.uniform(-1, 1, (2, gh, gw))
    y = (np.arange(height) + 0.5) / cell
    x = (np.arange(width) + 0.5) / cell
    y0, x0 = np.floor(y).astype(int), np.floor(x).astype(int)
    fy, fx = (y - y0)[:, None], (x - x0)[None, :]
    out = np.empty((2, height, width))
    for a in range(2):
        g = grid[a]
        out[a] = ((1 - fy) * (1 - fx) * g[y0][:, x0] + (1 - fy) * fx * g[y0][:, x0 + 1]
                  + fy * (1 - fx) * g[y0 + 1][:, x0] + fy * fx * g[y0 + 1][:, x0 + 1])
        out[a] /= max(np.abs(out[a]).max(), 1e-12)
    return out


def degrade(gt: np.ndarray, n_labels: int, rng: np.random.Generator, drop: int | None = None) -> np.ndarray:
    """A ground-truth map (labels 0..n_labels, 0 background) made to look like a 2D segmenter's output."""
    h, w = gt.shape
    out = np.zeros_like(gt)
    ys, xs = np.mgrid[0:h, 0:w]
    for label in range(1, n_labels + 1):
        if label == drop:
            continue
        d = smooth_field(h, w, rng) * SHIFT_PX
        sy = np.clip(np.rint(ys + d[0]).astype(int), 0, h - 1)
        sx = np.clip(np.rint(xs + d[1]).astype(int), 0, w - 1)
        out[gt[sy, sx] == label] = label
    flip = rng.random(gt.shape) < FLIP_SHARE
    out[flip] = (out[flip] + rng.integers(1, n_labels + 1, int(flip.sum()))) % (n_labels + 1)
    return out


def degraded_maps(maps: Sequence[np.ndarray], n_labels: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    missing_view = int(rng.integers(len(maps)))
    visible = [lab for lab in range(1, n_labels + 1) if (maps[missing_view] == lab).any()]
    missing = int(rng.choice(visible)) if visible else None
    return [degrade(m, n_labels, rng, missing if i == missing_view else None) for i, m in enumerate(maps)]


# ----------------------------------------------------------------------------------------------- metrics
def weighted_accuracy(labels: torch.Tensor, truth: torch.Tensor, weights: torch.Tensor) -> float:
    w = weights.double()
    return float((w * (labels.long() == truth.long()).double()).sum() / w.sum())


def mean_iou(pred: Sequence[torch.Tensor], gt: Sequence[torch.Tensor], objects: Sequence[int]) -> float:
    ious = []
    for lab in objects:
        inter = sum(int(((p == lab) & (g == lab)).sum()) for p, g in zip(pred, gt, strict=True))
        union = sum(int(((p == lab) | (g == lab)).sum()) for p, g in zip(pred, gt, strict=True))
        if union:
            ious.append(inter / union)
    return float(np.mean(ious)) if ious else float("nan")


class Case:
    """A composite with its cameras, true and degraded maps, prepared once for any number of lift settings."""

    def __init__(self, name: str, scenes: Sequence[sf.Splats], width: int, height: int, seed: int = 0):
        self.name = name
        self.scene, self.truth = composite(scenes)
        self.k = len(scenes)
        self.cameras, self.held_out = cameras_for(self.scene, width, height)
        self.maps = truth_maps(self.scene, self.truth, self.cameras)
        self.masks = degraded_maps(self.maps, self.k, seed)
        self.held_truth = [render_labels(self.scene, c, self.truth) for c in self.held_out]

    def evaluate(self, **options) -> dict:
        start = time.perf_counter()
        result = lift(self.scene, self.cameras, self.masks, **options)
        seconds = time.perf_counter() - start
        out = result.splats
        labels = out.extras["label"]
        acc = weighted_accuracy(labels, self.truth[result.parent], result.votes.total)
        pred = [render_labels(out, c) for c in self.held_out]
        miou = mean_iou(pred, self.held_truth, range(1, self.k + 1))
        return {"accuracy": acc, "miou": miou, "seconds": seconds, "split": result.n_split,
                "unknown": int((labels < 0).sum()), "splats": len(self.scene), "result": result, "pred": pred}


def validation_cases(width: int, height: int, tuning: bool) -> list[Case]:
    """Generated composites; ``tuning`` picks the seeds the defaults were chosen on, else fresh ones."""
    base = 1 if tuning else 11
    return [
        Case(f"capture+example (seeds {base},{base + 1})",
             [capture_like(30000, 0, seed=base), example_scene(0, seed=base + 1)], width, height, seed=base),
        Case(f"capture+tile+capture (seeds {base + 2}-{base + 4})",
             [capture_like(20000, 3, seed=base + 2), tile_like(8000, seed=base + 3),
              capture_like(15000, 3, seed=base + 4)], width, height, seed=base + 2),
    ]


EVALUATION = (("biker.compressed.ply", "fruit_drops_sh3.ply"),
              ("tile_lod1_sh3.ply", "fruit_drops_sh3.ply", "tile_lod2_sh3.ply"),
              ("biker.compressed.ply", "tile_lod1_sh3.ply", "tile_lod2_sh3.ply"))


def evaluation_cases(width: int, height: int) -> list[Case]:
    return [Case("+".join(n.split(".")[0] for n in names), [sf.load(DATA / n) for n in names], width, height, seed=7)
            for names in EVALUATION]


# ----------------------------------------------------------------------------------------------- refinement
def floor_scene(seed: int = 0, size: float = 0.15, spacing: float = 0.18) -> sf.Splats:
    """A floor (the plane y = 0) of large flat splats on a jittered grid over [-1, 1]^2 in x, z."""
    rng = np.random.default_rng(seed)
    g = np.arange(-1.0, 1.0 + 1e-9, spacing)
    x, z = (a.ravel() for a in np.meshgrid(g, g))
    n = len(x)
    jitter = rng.uniform(-0.4, 0.4, (2, n)) * spacing
    means = np.stack([x + jitter[0], np.zeros(n), z + jitter[1]], 1)
    angle = rng.uniform(0, math.pi, n)  # a turn about the normal (y)
    quats = np.stack([np.cos(angle / 2), np.zeros(n), np.sin(angle / 2), np.zeros(n)], 1)
    spread = size * rng.uniform(0.7, 1.4, (2, n))
    log_scales = np.log(np.stack([spread[0], np.full(n, 0.002), spread[1]], 1))
    sh = (rng.uniform(0.2, 0.8, (n, 1, 3)) - 0.5) / sf.sh.C0
    return sf.Splats.from_numpy(means=means, quats=quats, log_scales=log_scales, opacity_logits=np.full(n, 2.0),
                                sh=sh)


def floor_truth(scene: sf.Splats, camera: sf.Camera, split_x: float = 0.0) -> np.ndarray:
    """The geometric truth of a floor split at x = split_x: per pixel, 1 where its ray meets the floor at x < split_x,
    2 beyond, 0 where the render's alpha is below 1/2 (no floor there)."""
    h, w = camera.height, camera.width
    v, u = np.mgrid[0:h, 0:w] + 0.5
    d_cam = np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones_like(u)], -1)
    d = d_cam @ camera.rotation  # R^T applied to each row vector
    o = camera.center
    t = -o[1] / np.where(np.abs(d[..., 1]) > 1e-12, d[..., 1], 1e-12)
    x = o[0] + t * d[..., 0]
    with torch.no_grad():
        alpha = render(scene, camera).alpha.numpy()
    return np.where(alpha < 0.5, 0, np.where(x < split_x, 1, 2))


def refinement_rows(width: int, height: int) -> list[str]:
    """The floor split at x = 0.05 (off the splats' grid lines): splats straddle the boundary, so a whole-splat label
    cannot follow it; mIoU of the held-out label images against the geometric truth, with and without refinement."""
    rows = ["| scene | setting | splats after | mIoU (4 held-out views) | lift time (s) |", "|---|---|---:|---:|---:|"]
    for seed in (1, 2):
        scene = floor_scene(seed)
        lifting = orbit_cameras(scene, LIFT_VIEWS, width, height, elevation_degrees=45.0)
        held = orbit_cameras(scene, HELD_OUT_VIEWS, width, height, elevation_degrees=60.0,
                             azimuth_degrees=180.0 / LIFT_VIEWS)
        masks = degraded_maps([floor_truth(scene, c, 0.05) for c in lifting], 2, seed)
        truth = [torch.from_numpy(np.where(floor_truth(scene, c, 0.05) == 0, -1, floor_truth(scene, c, 0.05)))
                 for c in held]
        for label, options in (("refine off", {}), ("refine, share 0.25", {"refine": True, "boundary_share": 0.25}),
                               ("refine, share 0.35", {"refine": True, "boundary_share": 0.35}),
                               ("refine, share 0.45", {"refine": True, "boundary_share": 0.45})):
            start = time.perf_counter()
            result = lift(scene, lifting, masks, **options)
            seconds = time.perf_counter() - start
            pred = [render_labels(result.splats, c) for c in held]
            rows.append(f"| floor (seed {seed}, {len(scene):,} splats) | {label} | {len(result.splats):,} | "
                        f"{mean_iou(pred, truth, (1, 2)):.4f} | {seconds:.1f} |")
            print(rows[-1], file=sys.stderr, flush=True)
    return rows


# ----------------------------------------------------------------------------------------------- tables
def lift_rows(cases: Sequence[Case], settings: Sequence[tuple[str, dict]]) -> list[str]:
    rows = ["| composite | splats | setting | weighted accuracy | mIoU (4 held-out views) | unknown | split | "
            "lift time (s) |", "|---|---:|---|---:|---:|---:|---:|---:|"]
    for case in cases:
        for label, options in settings:
            r = case.evaluate(**options)
            ok = lambda v, bar: f"**{v:.4f}**" if v >= bar else f"{v:.4f} (below {bar})"  # noqa: E731
            rows.append(f"| {case.name} | {r['splats']:,} | {label} | {ok(r['accuracy'], BAR_ACCURACY)} | "
                        f"{ok(r['miou'], BAR_MIOU)} | {r['unknown']:,} | {r['split']:,} | {r['seconds']:.1f} |")
            print(rows[-1], file=sys.stderr, flush=True)
    return rows


def cluster_rows(cases: Sequence[Case]) -> list[str]:
    """ARI of ``segment.cluster`` (k = scenes) on latent, position and both, and of ``connected_components`` at its
    defaults (no k). The latents are encoded once per composite and shared by the two latent rows (``cluster``
    would encode them per call: the same numbers, twice the time)."""
    rows = ["| composite | splats | k | latent | position | latent+position | connected components (parts) | "
            "encode (s) |", "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for case in cases:
        start = time.perf_counter()
        blocks = feature_blocks(case.scene, ("latent", "position"))
        encode = time.perf_counter() - start
        aris = []
        for names in (("latent",), ("position",), ("latent", "position")):
            x = feature_matrix({n: blocks[n] for n in names})
            aris.append(adjusted_rand_index(kmeans(x, case.k, seed=0).labels, case.truth))
        parts = connected_components(case.scene)
        rows.append(f"| {case.name} | {len(case.scene):,} | {case.k} | {aris[0]:.3f} | {aris[1]:.3f} | {aris[2]:.3f} | "
                    f"{adjusted_rand_index(parts, case.truth):.3f} ({len(parts.unique())}) | {encode:.0f} |")
        print(rows[-1], file=sys.stderr, flush=True)
    return rows


def speed_rows(width: int, height: int) -> list[str]:
    scene = sf.load(DATA / "biker.compressed.ply")
    cams = orbit_cameras(scene, LIFT_VIEWS, width, height)
    parts = cluster(scene, 3, features=("position",)) + 1
    maps = degraded_maps(truth_maps(scene, parts, cams), 3, seed=3)
    rows = ["| scene | splats | views | setting | lift time (s) | bar |", "|---|---:|---:|---|---:|---|"]
    for label, options in (("defaults", {}), ("refine=True", {"refine": True})):
        start = time.perf_counter()  # the first call of a process also loads the compiled kernels (numba's cache)
        lift(scene, cams, maps, **options)
        seconds = time.perf_counter() - start
        bar = f"<= {BAR_SECONDS:.0f} s: {'met' if seconds <= BAR_SECONDS else 'missed'}" if not options else "-"
        rows.append(f"| biker.compressed.ply | {len(scene):,} | {LIFT_VIEWS} at {width}x{height} | {label} | "
                    f"{seconds:.1f} | {bar} |")
        print(rows[-1], file=sys.stderr, flush=True)
    return rows


def figure(case: Case, path: Path) -> None:
    """Held-out view 0: render | true labels | the lifted labels over the render; and lifting view 0's degraded
    mask beside its truth."""
    r = case.evaluate()
    cam = case.held_out[0]
    with torch.no_grad():
        rgb = render(case.scene, cam).rgb.clamp(0, 1)
    as_labels = lambda m: np.where(m == 0, -1, m)  # noqa: E731  (mask background 0 drawn black)
    tiles = [rgb, label_colours(case.held_truth[0]), overlay(rgb, r["pred"][0]),
             label_colours(as_labels(case.maps[0])), label_colours(as_labels(case.masks[0]))]
    names = ["held-out render", "true labels", "lifted labels (overlay)", "lifting view 0: true mask",
             "lifting view 0: degraded mask"]
    save_image(contact_sheet(tiles, names, columns=len(tiles), max_tile_width=cam.width), path)


def _load() -> str:
    return "/".join(f"{v:.1f}" for v in os.getloadavg())


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--validation", action="store_true", help="lifting on generated composites (fresh seeds)")
    parser.add_argument("--evaluation", action="store_true", help="lifting on composites of the shared scenes")
    parser.add_argument("--cluster", action="store_true", help="with --validation / --evaluation: clustering ARI")
    parser.add_argument("--refinement", action="store_true", help="boundary refinement on a floor split in two")
    parser.add_argument("--speed", action="store_true", help="lifting time on biker.compressed.ply")
    parser.add_argument("--sweep", action="store_true", help="parameter sweeps on the tuning validation seeds")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--figure", type=Path, default=None,
                        help="write the overlay figures here (default with no section flags: docs/segment)")
    args = parser.parse_args(argv)
    everything = not (args.validation or args.evaluation or args.refinement or args.speed or args.sweep)
    if everything:
        args.validation = args.evaluation = args.cluster = args.refinement = args.speed = True
        args.figure = args.figure or REPO / "docs" / "segment"
    if args.figure is not None:
        args.figure.mkdir(parents=True, exist_ok=True)
    settings = [("defaults", {}), ("refine=True", {"refine": True})]
    print(f"torch threads {torch.get_num_threads()}; load averages (1/5/15 min) at start {_load()}: the machine is "
          "shared, so times are upper bounds. Views: 12 for lifting, 4 held out, "
          f"{args.width}x{args.height}.\n")
    if args.sweep:
        sweep(args.width, args.height)
    sections = []
    if args.validation:
        cases = validation_cases(args.width, args.height, tuning=False)
        sections.append(("Lifting, validation composites (generated; seeds not used for tuning)",
                         lift_rows(cases, settings)))
        if args.cluster:
            sections.append(("Clustering ARI, validation composites", cluster_rows(cases)))
        if args.figure is not None:
            figure(cases[1], args.figure / "overlay_validation.png")
    if args.evaluation:
        cases = evaluation_cases(args.width, args.height)
        sections.append(("Lifting, evaluation composites (shared scenes, measured once)", lift_rows(cases, settings)))
        if args.cluster:
            sections.append(("Clustering ARI, evaluation composites", cluster_rows(cases)))
        if args.figure is not None:
            figure(cases[0], args.figure / "overlay_evaluation.png")
    if args.refinement:
        sections.append(("Boundary refinement: a floor split at x = 0.05 (validation)",
                         refinement_rows(args.width, args.height)))
    if args.speed:
        sections.append(("Speed", speed_rows(640, 480)))
    for title, rows in sections:
        print(f"### {title}\n")
        print("\n".join(rows) + "\n")
    print(f"load averages at the end {_load()}")
    return 0


def sweep(width: int, height: int) -> None:
    """One parameter at a time about the defaults, on the tuning seeds' composites."""
    cases = validation_cases(width, height, tuning=True)
    grid = [("background_bias", [0.5, 0.8, 1.0, 1.25, 1.5, 2.0]), ("knn", [0, 8, 16, 32]),
            ("knn_majority", [0.5, 0.6, 0.75, 0.9]), ("min_agreement", [0.0, 0.3, 0.5]),
            ("boundary_share", [0.25, 0.35, 0.45])]
    for key, values in grid:
        for v in values:
            options = {key: v, **({"refine": True} if key == "boundary_share" else {})}
            runs = [case.evaluate(**options) for case in cases]
            accuracy = " ".join(f"{r['accuracy']:.4f}" for r in runs)
            miou = " ".join(f"{r['miou']:.4f}" for r in runs)
            print(f"{key}={v}: accuracy {accuracy}; mIoU {miou}", file=sys.stderr, flush=True)


if __name__ == "__main__":
    sys.exit(main())
