"""Files and figures of the latent-space studies (what ``splatfield vae robustness / interpolate / cluster``
write): every file atomic, every figure also an image."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from torch import Tensor

from .._atomic import atomic_write
from ..edit import colour_by_label
from ..imageio import contact_sheet, save_image
from ..io import ply, save
from ..orbit import orbit_cameras
from ..plots import line_plot
from ..render import render
from ..splats import Splats
from .codec import VAECodec
from .latent_space import interpolate, morph_strip


def write_json(obj: object, path: str | os.PathLike) -> None:
    """``obj`` as indented JSON at ``path``, atomically."""
    with atomic_write(path, "w", encoding="utf-8") as f:
        json.dump(obj, f, indent=1)


def write_robustness(result: Mapping, names: Sequence[str], out_dir: str | os.PathLike, title: str) -> None:
    """``robustness.png`` (PSNR against sigma, one curve per model in ``names``) and ``robustness.json``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plot = line_plot(result["sigmas"], {n: result[n] for n in names}, title, "sigma (x per-dimension spread)",
                     "PSNR (dB)")
    save_image(plot, out / "robustness.png")
    write_json(dict(result), out / "robustness.json")


def scene_morph_strip(a: Splats, b: Splats, codecs: Mapping[str, VAECodec], steps: int, tile: int) -> np.ndarray:
    """Whole scenes ``a`` -> ``b`` morphing (every splat), one row per method, framed on both together."""
    cam = orbit_cameras(Splats.concat([a.without_extras(), b.without_extras()]), 1, tile, tile)[0]
    frames = {name: interpolate(a, b, steps, "latent", codec) for name, codec in codecs.items()}
    frames.update({m: interpolate(a, b, steps, m) for m in ("theta", "theta_linear")})
    return morph_strip(frames, camera=cam, index=None)


def write_interpolation(study: Mapping, strip: np.ndarray, out_dir: str | os.PathLike) -> None:
    """``strip.png`` and ``interpolate.json`` (the study without its frames)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    save_image(strip, out / "strip.png")
    write_json({k: v for k, v in study.items() if k != "frames"}, out / "interpolate.json")


def write_clusters(out_dir: str | os.PathLike, splats: Splats, truth: Tensor,
                   labels: Mapping[str, Mapping[str, Tensor]], width: int = 320, height: int = 240) -> None:
    """``composite.ply``, ``clusters_<method>.ply`` (int vertex property ``cluster``) and ``clusters.png``
    (the composite coloured by the truth and by each method's clusters, from one camera)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    save(splats, out / "composite.ply")
    cam = orbit_cameras(splats, 1, width, height, elevation_degrees=35.0)[0]
    panels, names = [], []
    for name, by_key in [("truth", {"features": truth}), *labels.items()]:
        if name != "truth":
            ply.write(splats.with_extras(cluster=by_key["features"]), out / f"clusters_{name}.ply")
        for key, value in by_key.items():
            panels.append(render(colour_by_label(splats, value), cam).rgb.clamp(0, 1))
            names.append(name if key == "features" else f"{name} +position")
    save_image(contact_sheet(panels, names, columns=len(panels), max_tile_width=width), out / "clusters.png")
