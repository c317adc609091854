"""Zero-shot evaluation of embedding models on real scenes: field W2 per Gaussian and scene metrics of
reconstructed vs original renders, models side by side, with a markdown report and a figure."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

import torch

from ..splats import Splats
from .sh_fidelity import sh_band_r2

# The authors' evaluation metric: Sinkhorn W2 with colour weight 0.01 and a small blur.
EVAL_LAM = 0.01
EVAL_BLUR = 0.01


def field_w2(original: Splats, reconstructed: Splats, n_points: int = 144, lam: float = EVAL_LAM,
             blur: float = EVAL_BLUR, batch: int = 256) -> torch.Tensor:
    """(N,) squared Sinkhorn W2 between the fields of corresponding Gaussians (both in the normalised frame
    of the original, so the value is comparable across sizes and models)."""
    from ..field import sample
    from .losses import sinkhorn_w2

    a = sample(original, n_points=n_points)
    b = sample(reconstructed.with_sh_degree(original.sh_degree), n_points=n_points)
    # put the reconstruction into the original's normalised frame (its own size may differ slightly)
    scale = torch.exp(b.log_size - a.log_size)[:, None, None]
    offset = ((b.centers - a.centers) / torch.exp(a.log_size)[:, None])[:, None, :]
    pts_b = b.points * scale + offset
    ca = a.cloud().float()
    cb = torch.cat([pts_b, b.colors, b.opacity[..., None]], -1).float()
    out = [sinkhorn_w2(ca[i:i + batch], cb[i:i + batch], lam=lam, blur=blur, scaling=0.7, iters_per_stage=3,
                       final_iters=50, debias=False) for i in range(0, len(ca), batch)]
    return torch.cat(out) if out else torch.zeros(0)


def _default_models(sh_degree: int) -> list[str]:
    tag = "sh0" if sh_degree == 0 else "sh3"
    return [f"sfvae-{tag}", f"param-{tag}"]


def evaluate_scenes(
    scenes: Sequence[tuple[Path, Splats]],
    models: Sequence[str] | None = None,
    views: int = 8,
    width: int = 640,
    height: int = 480,
    cameras_path: Path | None = None,
    field_samples: int = 2000,
    out_dir: Path | None = None,
    console=None,
    seed: int = 0,
) -> dict:
    """Reconstruct each scene with each model and measure it.

    Returns ``{"rows": [{scene, model, field_w2, psnr, ssim, lpips, sh_r2, seconds, count}], "settings": ...}``
    (``sh_r2``: :func:`~splatfield.vae.sh_fidelity.sh_band_r2` of the reconstruction's SH against the scene's,
    at the lower of the two degrees: ``dc``, and for SH scenes ``b1``.. and ``rest`` = bands 1-3);
    with ``out_dir``, also writes ``report.md`` and one figure per scene (original | each model | error
    map of the first model) under it.
    """
    from .. import vae
    from ..compare import compare_scenes
    from ..imageio import contact_sheet, error_map, save_image
    from ..io.cameras import load_cameras
    from ..orbit import orbit_cameras

    rows, figures = [], []
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
    for path, splats in scenes:
        names = list(models) if models else _default_models(splats.sh_degree)
        cams = load_cameras(cameras_path) if cameras_path else orbit_cameras(splats, views, width, height)
        g = torch.Generator().manual_seed(seed)
        subset = torch.randperm(len(splats), generator=g)[: min(field_samples, len(splats))]
        panels, labels = [], []
        for name in names:
            codec = vae.load(name)
            t0 = time.perf_counter()
            recon = codec.reconstruct(splats)
            seconds = time.perf_counter() - t0
            w2 = field_w2(splats[subset], recon[subset])
            degree = min(splats.sh_degree, recon.sh_degree)
            sh_r2 = sh_band_r2(recon.with_sh_degree(degree).sh, splats.with_sh_degree(degree).sh)
            cmp = compare_scenes(splats, recon, cams, keep_renders=True)
            rows.append({"scene": Path(path).name, "model": name, "model_id": codec.model_id,
                         "field_w2": float(w2.mean()), "field_w2_median": float(w2.median()),
                         "psnr": cmp.psnr, "ssim": cmp.ssim, "lpips": cmp.lpips, "sh_r2": sh_r2, "seconds": seconds,
                         "count": len(splats), "views": len(cams)})
            if console is not None:
                console.print(f"{Path(path).name} / {name}: PSNR {cmp.psnr:.2f} dB, LPIPS {cmp.lpips:.4f}, "
                              f"field W2 {float(w2.mean()):.4g} ({seconds:.0f} s)")
            if not panels:
                panels.append(cmp.renders_a[0])
                labels.append("original")
            panels.append(cmp.renders_b[0])
            labels.append(f"{name} {cmp.psnr:.1f} dB")
        if len(panels) > 1:
            panels.append(error_map(panels[0], panels[1]))
            labels.append(f"|original - {names[0]}|")
        if out_dir is not None:
            fig = out_dir / f"{Path(path).stem}.png"
            save_image(contact_sheet(panels, labels, columns=len(panels), max_tile_width=width), fig)
            figures.append((Path(path).name, fig.name))
    results = {"rows": rows, "settings": {"views": views, "width": width, "height": height,
                                          "field_samples": field_samples, "field_lam": EVAL_LAM,
                                          "field_blur": EVAL_BLUR}}
    if out_dir is not None:
        _write_report(out_dir / "report.md", results, figures)
    return results


def _write_report(path: Path, results: dict, figures: list[tuple[str, str]]) -> None:
    from .._atomic import atomic_write

    s = results["settings"]
    lines = [
        "# Zero-shot reconstruction report\n",
        f"Scene metrics: {s['views']} orbit views at {s['width']}x{s['height']} (the cameras of `splatfield "
        f"compare`), reconstructed vs original renders. Field W2: squared Sinkhorn W2 (colour weight "
        f"{s['field_lam']}, blur {s['field_blur']}) between the fields of {s['field_samples']} random Gaussians "
        "and their reconstructions, in the original's normalised frame.\n",
        "SH R^2: per splat, the reconstruction's coefficients against the scene's, per band (1 perfect, 0 no "
        "better than every splat's band set to the scene's mean; '-' where the scene has no such band or it is "
        "constant).\n",
        "| scene | model | splats | field W2 (mean / median) | PSNR (dB) | SSIM | LPIPS | SH R^2 DC | SH R^2 bands 1-3 "
        "| time (s) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results["rows"]:
        r2 = {k: "-" if v != v else f"{v:.3f}" for k, v in r["sh_r2"].items()}  # NaN: a constant band
        lines.append(f"| {r['scene']} | {r['model']} | {r['count']:,} | {r['field_w2']:.4g} / "
                     f"{r['field_w2_median']:.4g} | {r['psnr']:.2f} | {r['ssim']:.4f} | {r['lpips']:.4f} | "
                     f"{r2.get('dc', '-')} | {r2.get('rest', '-')} | {r['seconds']:.0f} |")
    lines.append("")
    for scene, fig in figures:
        lines += [f"## {scene}\n", f"![{scene}]({fig})\n"]
    with atomic_write(path, "w", encoding="utf-8") as f:
        f.write("\n".join(lines))


__all__ = ["evaluate_scenes", "field_w2"]
