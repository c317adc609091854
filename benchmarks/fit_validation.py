"""Validation data for fitting: renders of generated scenes with known cameras, written in each dataset layout, and
fits of them under settings given on the command line. Every default of ``splatfield.fit`` was chosen here, never
on the bar scenes (templeSparseRing, figurine_colmap).

Datasets (made once under ``--root``):

- ``object_ring``: the example scene's torus knot and spheres (no floor) on black, 16 views on a ring at 320x240,
  a Middlebury ``*_par.txt`` (no sparse points): like templeSparseRing.
- ``capture``: a capture-like scene (ground, boxes, spheres, far background), 23 views around it at 250x165, a
  binary COLMAP model with 3000 noisy sparse points: like figurine_colmap at a quarter of its resolution.
- ``capture_photo``: ``capture`` as a camera and COLMAP would deliver it: every photo with its own exposure
  (gain e^N(0, 0.1)) and white balance (e^N(0, 0.03) per channel), sensor noise (sigma 0.02) and 8-bit
  rounding, and the model's poses off by about 0.1 degree and 0.1% of the scene's size (COLMAP's
  reprojection error on a good capture is below a pixel): what real photos hold that exact renders do not,
  so that held-out views can be worse than training ones for reasons other than unseen parts.
- ``alpha_transforms``: the example scene's knot and spheres as RGBA photos, 16 views at 200x150, a
  ``transforms.json``.

Usage: ``python benchmarks/fit_validation.py DATASET [KEY=VALUE ...]`` (FitConfig fields, e.g.
``iterations=3000 max_splats=60000``); prints one JSON line with the held-out scores and timings.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

import splatfield  # noqa: F401  (first: its OpenMP wait policy must precede torch)

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import torch  # noqa: E402
from validation_scenes import capture_like  # noqa: E402

from splatfield.example import example_scene  # noqa: E402
from splatfield.fit import FitConfig, fit, load_dataset  # noqa: E402
from splatfield.fit.synthetic import ring_cameras, sparse_points, write_dataset  # noqa: E402

DATASETS = ("object_ring", "capture", "capture_photo", "alpha_transforms")


def _object(seed: int) -> splatfield.Splats:
    """The example scene without its floor (the floor is the 14,400 splats after the knot's 16,000)."""
    s = example_scene(3, seed=seed)
    keep = torch.ones(len(s), dtype=torch.bool)
    keep[16000:16000 + 120 * 120] = False
    return s[keep]


def make(name: str, root: Path) -> Path:
    """Write validation dataset ``name`` under ``root`` (once); the path to load."""
    folder = root / name
    done = folder / ".complete"
    if name == "object_ring":
        path = folder
    elif name in ("capture", "capture_photo"):
        path = folder
    elif name == "alpha_transforms":
        path = folder / "transforms.json"
    else:
        raise ValueError(f"unknown validation dataset {name!r}; choose one of {', '.join(DATASETS)}")
    if done.exists():
        return path
    if name == "object_ring":
        scene = _object(21)
        write_dataset(scene, ring_cameras(scene, 16, 320, 240, elevations=(20.0,)), folder, "middlebury")
    elif name == "capture":
        scene = capture_like(60000, 3, seed=22)
        cams = ring_cameras(scene, 23, 250, 165, elevations=(20.0, 45.0), fov_y_degrees=50.0)
        write_dataset(scene, cams, folder, "colmap", points=sparse_points(scene, 3000, 0.003, seed=22))
    elif name == "capture_photo":
        scene = capture_like(60000, 3, seed=22)
        cams = ring_cameras(scene, 23, 250, 165, elevations=(20.0, 45.0), fov_y_degrees=50.0)
        write_dataset(scene, cams, folder, "colmap", points=sparse_points(scene, 3000, 0.003, seed=22))
        _as_photographed(folder, cams, float(np.ptp(scene.means.numpy(), 0).max()), seed=22)
    else:
        scene = _object(23)
        write_dataset(scene, ring_cameras(scene, 16, 200, 150), folder, "transforms", alpha=True)
    done.write_text("")
    return path


def _as_photographed(folder: Path, cams: list, size: float, seed: int) -> None:
    """Degrade a rendered COLMAP dataset in place as ``capture_photo`` describes."""
    from PIL import Image

    from splatfield.io.colmap import write_colmap_cameras

    rng = np.random.default_rng(seed)
    for cam in cams:
        path = folder / "images" / cam.name
        rgb = np.asarray(Image.open(path).convert("RGB"), dtype=np.float64) / 255
        gain = np.exp(rng.normal(0, 0.1)) * np.exp(rng.normal(0, 0.03, 3))
        rgb = rgb * gain + rng.normal(0, 0.02, rgb.shape)
        Image.fromarray(np.round(np.clip(rgb, 0, 1) * 255).astype(np.uint8)).save(path)
    jittered = []
    for cam in cams:
        axis = rng.normal(size=3)
        angle = np.radians(0.1) * rng.normal()
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]]) / np.linalg.norm(axis)
        turn = np.eye(4)
        turn[:3, :3] = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k
        turn[:3, 3] = rng.normal(0, 0.001 * size / np.sqrt(3), 3)
        jittered.append(dataclasses.replace(cam, world_to_camera=turn @ cam.world_to_camera))
    write_colmap_cameras(jittered, folder / "sparse" / "0", binary=True)


def _value(text: str):
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return {"none": None, "true": True, "false": False}.get(text.lower(), text)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dataset", choices=DATASETS)
    p.add_argument("settings", nargs="*", help="FitConfig fields as KEY=VALUE")
    p.add_argument("--root", type=Path, default=Path(os.environ.get("TMPDIR", "/tmp")) / "splatfield-fit-validation")
    p.add_argument("--out", type=Path, default=None, help="work folder of the fit (default: under --root)")
    a = p.parse_args()
    settings = dict(s.split("=", 1) for s in a.settings)
    config = FitConfig(**{k: _value(v) for k, v in settings.items()})
    ds = load_dataset(make(a.dataset, a.root))
    out = a.out or a.root / "runs" / (a.dataset + "".join(f"_{k}-{v}" for k, v in sorted(settings.items())))
    t = time.perf_counter()
    fit(ds, config, out, progress=False)
    wall = time.perf_counter() - t
    summary = json.loads((out / "eval.json").read_text())
    print(json.dumps({"dataset": a.dataset, **settings, "wall_s": round(wall, 1),
                      "test_psnr": round(summary["test"]["psnr"], 3), "test_lpips": round(summary["test"]["lpips"], 4),
                      "train_psnr": round(summary["train"]["psnr"], 3), "n_splats": summary["n_splats"],
                      "per_step": summary["time_per_step_s"], "load": os.getloadavg()[0]}))


if __name__ == "__main__":
    main()
