"""Does the SF-VAE learn SH bands 1-3? Short trainings of small SF-VAEs, old colour path against the new one.

Every variant is trained with the same recipe on the same stream of random Gaussians whose bands 1-3 have
a realistic spread (``--band-sh-std``, ``--sh-channel-corr``: the values ``sh_spread.py`` measured), then
measured on (a) 500 held-out random Gaussians of that distribution (the run's ``val.csv``), (b) the
validation scene ``capture_like(3000, 3, seed=3)`` of ``validation_scenes.py`` (another SH distribution,
zero-shot) and (c) the real scenes of the validation set V (``tiny_sh3`` and the validation halves of the
fitted scenes in ``--val-dir``, docs/PROTOCOL.md section 1): R^2 of the DC and of bands 1-3 per splat, field
W2 and covariance error. No evaluation scene is read. Results in docs/VIEW_COLOUR.md.

    .venv/bin/python benchmarks/view_colour_probe.py [--steps 300] [--variants 0,3] [--sh-spread-range 0.1 1]
        [--out runs/view_colour_probe]
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
from pathlib import Path

from splatfield.vae.codec import VAECodec
from splatfield.vae.sh_fidelity import sh_band_r2
from splatfield.vae.train import TrainConfig, load_model, train
from splatfield.vae.validation_set import build_validation_set

HERE = Path(__file__).resolve().parent
DATA = Path(os.environ.get("SPLATFIELD_DATA", HERE.parent.parent / "shared" / "data"))
sys.path.insert(0, str(HERE))
from validation_scenes import capture_like  # noqa: E402

# name -> (colour_input, colour_head, view_weight)
VARIANTS = {
    "old: rgb input, per-point colour head": ("rgb", "points", 0.0),
    "rgb input, SH head, view loss": ("rgb", "sh", 10.0),
    "SH-basis input, per-point head, view loss": ("sh", "points", 10.0),
    "new: SH-basis input, SH head, view loss": ("sh", "sh", 10.0),
    "new without the view loss": ("sh", "sh", 0.0),
    "SH-basis input + its mean to the heads, SH head, view loss": ("sh+mean", "sh", 10.0),
}


def config(colour_input: str, colour_head: str, view_weight: float, a: argparse.Namespace) -> TrainConfig:
    return TrainConfig(model="sfvae", sh_degree=3, loss="chamfer", matching="direction", lam=2.0,
                       pooling="max+mean", geometry="affine", colour_input=colour_input, colour_head=colour_head,
                       view_weight=view_weight, latent_dim=32, encoder_widths=[32, 64, 128], decoder_width=128,
                       batch_size=a.batch_size, steps=a.steps, lr=1e-3, warmup_steps=30, beta=a.beta, seed=0,
                       band_sh_std=a.band_sh_std, sh_channel_corr=a.sh_channel_corr,
                       sh_spread_range=a.sh_spread_range, val_size=500,
                       val_every=a.steps, ckpt_every=a.steps, log_every=10)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--batch-size", type=int, default=128)
    p.add_argument("--beta", type=float, default=1e-4)
    p.add_argument("--band-sh-std", type=float, nargs=3, default=[0.13, 0.13, 0.16])
    p.add_argument("--sh-channel-corr", type=float, default=0.8)
    p.add_argument("--sh-spread-range", type=float, nargs=2, default=[1.0, 1.0], metavar=("LO", "HI"))
    p.add_argument("--val-dir", type=Path, default=Path("runs/val"), help="fitted scenes temple.ply, figurine.ply")
    p.add_argument("--out", type=Path, default=Path("runs/view_colour_probe"))
    p.add_argument("--variants", default=",".join(str(i) for i in range(len(VARIANTS))),
                   help="comma-separated indices into VARIANTS")
    a = p.parse_args()
    scene = capture_like(3000, 3, seed=3)
    real = build_validation_set(data_dir=DATA, val_dir=a.val_dir).scenes
    real = {name: s for name, s in real.items() if s.sh_degree == 3 and name.count("/") < 2}  # not the rotations
    names = list(VARIANTS)
    rows = []
    for i in (int(x) for x in a.variants.split(",")):
        name = names[i]
        out = a.out / f"variant{i}"
        path = train(config(*VARIANTS[name], a), out, resume=True, progress=False)
        with open(out / "val.csv", newline="") as f:
            val = list(csv.DictReader(f))[-1]
        with open(out / "log.csv", newline="") as f:
            seconds = float(list(csv.DictReader(f))[-1]["elapsed_s"])
        model, _ = load_model(path)
        codec = VAECodec(model, "probe", precision="float32")
        recon = codec.reconstruct(scene)
        r2 = sh_band_r2(recon.sh, scene.sh)
        real_r2 = {n: sh_band_r2(codec.reconstruct(s).sh, s.sh) for n, s in real.items()}
        rows.append((name, val, r2, real_r2, seconds))
        print(f"done: {name} ({seconds:.0f} s)", file=sys.stderr)
    print(f"{a.steps} steps of {a.batch_size} Gaussians, beta {a.beta}, bands 1-3 std {a.band_sh_std}, "
          f"channel correlation {a.sh_channel_corr}, spread factor log-uniform in {a.sh_spread_range}\n")
    real_names = list(real)
    print("| variant | random: R^2 DC | random: R^2 b1 / b2 / b3 | random: R^2 bands 1-3 | field W2 | cov. rel. err "
          "| capture_like: R^2 DC / bands 1-3 | " + " | ".join(f"{n}: R^2 b1 / b2 / b3 / bands 1-3" for n in real_names)
          + " | train s |")
    print("|---|" + "---:|" * (7 + len(real_names)))
    for name, val, r2, real_r2, seconds in rows:
        bands = " / ".join(f"{float(val[f'sh_r2_b{b}']):.3f}" for b in (1, 2, 3))
        real_cells = " | ".join(" / ".join(f"{real_r2[n][k]:.3f}" for k in ("b1", "b2", "b3", "rest"))
                                for n in real_names)
        print(f"| {name} | {float(val['sh_r2_dc']):.4f} | {bands} | {float(val['sh_r2_rest']):.3f} | "
              f"{float(val['w2']):.4f} | {float(val['cov_rel_err']):.3f} | {r2['dc']:.4f} / {r2['rest']:.3f} | "
              f"{real_cells} | {seconds:.0f} |")


if __name__ == "__main__":
    main()
