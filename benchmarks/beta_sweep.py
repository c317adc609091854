"""The beta sweep of docs/PROTOCOL.md sections 4-5: train every run of a sweep spec, score it on V, draw the curve.

A spec is a model list, an SH degree, the baseline's loss variants, a view_weight grid, a beta grid and the
step counts; every combination is one run, trained with ``splatfield.vae.train.train`` into
``<out>/<run-id>/``. A run killed at any moment continues from its last checkpoint when the same command is
run again, and a finished run is skipped. Each finished run is then scored on the validation set V
(``splatfield.vae.validation_set``; never the evaluation scenes): per scene, the PSNR of the reconstruction
against the original at sigma 0 (8 orbit views at 320x240) and the PSNR lost under latent noise of sigma 0.1
and 0.3 (4 views at 320x240), both with ``splatfield.vae.latent_space.robustness`` (what ``splatfield vae
robustness`` runs); plus the trainer's validation metrics on 2,000 random Gaussians of the realistic band
spread (``val_seed`` 4321). The scores are cached in ``<run-id>/v_eval.json`` for the V and the model file
they were measured on.

The report (``<docs>/beta_sweep_sh<D>.{csv,png,md}``; every run of that degree under ``<out>`` scored on the
same V) has the curve of fidelity against the loss at sigma 0.3, one line per model and recipe, the shipped
point of each model by the rule of section 5 (``splatfield.vae.selection``), and the doubling test of section
3 (``splatfield.vae.convergence``) for every recipe trained at S and 2S steps. Each run's ``val.csv`` and
``v_eval.json`` are copied beside it (``<docs>/beta_sweep/<run-id>/``).

    python benchmarks/beta_sweep.py --quick                          # tiny smoke sweep (a minute or two)
    python benchmarks/beta_sweep.py --sh-degree 0 --steps 3200       # both models, the protocol's beta grid
    python benchmarks/beta_sweep.py --sh-degree 0 --report-only      # re-derive the report from the runs

``--shard I/N`` trains and scores every N-th run only (two processes on two cores: ``--shard 0/2`` and
``--shard 1/2``, each with ``OMP_NUM_THREADS=1``); the report then covers every run scored so far.
``--skip-eval`` trains only; ``--skip-train --score-all`` scores every finished run of the degree under
``--out``, whatever spec made it; ``--seeds 0,1,2`` adds the noise floor's seeds (into an ``--out`` of their
own, so that short runs never compete in the selection). docs/PROTOCOL.md's "Launching" has the real sweep.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import io
import itertools
import json
import math
import os
import shlex
import shutil
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import splatfield  # noqa: F401  (first: its OpenMP wait policy must precede torch, imported where needed)
from splatfield._atomic import atomic_write
from splatfield.vae.convergence import doubling_converged, last_val_loss
from splatfield.vae.provenance import file_sha256
from splatfield.vae.selection import MAX_LOSS_01_DB, MAX_LOSS_03_DB, RunScore, select_shipped
from splatfield.vae.train import _RUNTIME_FIELDS, MODEL_FILE, TrainConfig, evaluate, load_model, train
from splatfield.vae.validation_set import ValidationSet, build_validation_set, write_training_pool

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))
from validation_scenes import validation_set  # noqa: E402

DATA = Path(os.environ.get("SPLATFIELD_DATA", REPO.parent / "shared" / "data"))
BETAS = (3e-5, 1e-4, 3e-4, 1e-3, 3e-3)
PARAM_VARIANTS = ("theta", "field", "both")
SIGMAS = (0.1, 0.3)
EVAL_FILE = "v_eval.json"
# PROTOCOL.md section 1: the second random set of V, from the realistic band spread
REALISTIC_SEED, REALISTIC_SIZE = 4321, 2000
# The band spread `benchmarks/sh_spread.py --val-dir runs/val` measured on V's real scenes (tiny_sh3 and the
# fitted ones), with the lower end of the spread range chosen on V by `view_colour_probe.py`: docs/VIEW_COLOUR.md.
BAND_SH_STD = (0.134, 0.130, 0.163)
SH_CHANNEL_CORR = 0.68
SH_SPREAD_RANGE = (0.1, 1.0)

# The recipe of docs/TRAINING.md (session 3), with the view-dependent colour path of the SF-VAE.
COMMON = dict(batch_size=256, lr=1e-3, seed=0, warmup_steps=60, val_size=500)
SFVAE = dict(model="sfvae", loss="chamfer", lam=2.0, matching="direction", pooling="max+mean", geometry="affine",
             colour_input="sh", colour_head="sh")
PARAM = {"theta": dict(model="param", loss="none", theta_weight=1.0),
         "field": dict(model="param", loss="chamfer", theta_weight=0.0, matching="direction", lam=2.0),
         "both": dict(model="param", loss="chamfer", theta_weight=1.0, matching="direction", lam=2.0)}
# --quick: a network of a few hundred parameters, a few steps, small scenes, few small views
QUICK = dict(latent_dim=4, n_points=96, encoder_widths=[8, 8], decoder_width=8, batch_size=16, val_size=16,
             val_every=6, ckpt_every=4, warmup_steps=2, log_every=2)
QUICK_SCENE_SPLATS = 400


@dataclass(frozen=True)
class Run:
    run_id: str      # <model>-sh<D>-<variant>-vw<view_weight>-b<beta>-s<steps>[-pool<f>][-seed<n>]
    config: TrainConfig


def _floats(text: str) -> list[float]:
    return [float(v) for v in text.split(",") if v.strip()]


def _ints(text: str) -> list[int]:
    return [int(v) for v in text.split(",") if v.strip()]


def matched_param_width(sfvae_fields: dict) -> int:
    """Hidden width of the ParamVAE whose parameter count is nearest the SF-VAE of ``sfvae_fields``."""
    from splatfield.vae.models import ParamVAE, count_parameters

    sf = TrainConfig(**sfvae_fields)
    target = count_parameters(sf.build_model())
    return ParamVAE(sf.sh_degree, sf.latent_dim, None, sf.param_depth, target_params=target).config["hidden_width"]


def log_cadence(steps: int) -> dict[str, int]:
    """docs/TRAINING.md's cadence (log every 10 steps, validate every 400, checkpoint every 100) up to 3200 steps;
    longer runs log 320 rows, validate 8 times and checkpoint 32 times, so that a baseline of 100x the steps keeps
    a log.csv of tens of kB and does not spend its time writing checkpoints."""
    return {"log_every": max(10, steps // 320), "val_every": max(400, steps // 8), "ckpt_every": max(100, steps // 32)}


def build_runs(a: argparse.Namespace, pool: list[Path]) -> list[Run]:
    """Every run of the spec, in a fixed order (models as in --models; the shards split it)."""
    base = {**COMMON, **(QUICK if a.quick else {}), "sh_degree": a.sh_degree, "device": a.device}
    if a.batch_size is not None:
        base["batch_size"] = a.batch_size
    if a.sh_degree > 0:
        base.update(band_sh_std=list(a.band_sh_std), sh_channel_corr=a.sh_channel_corr,
                    sh_spread_range=list(a.sh_spread_range))
    if pool and a.pool_fraction > 0:
        base.update(pool_paths=[str(p) for p in pool], pool_fraction=a.pool_fraction)
    sf_fields = {**base, **SFVAE}
    width = matched_param_width(sf_fields)
    tag = f"-pool{a.pool_fraction:g}" if pool and a.pool_fraction > 0 else ""
    runs = []
    for model in a.models:
        variants = ["field"] if model == "sfvae" else a.param_loss
        steps_list = a.steps if model == "sfvae" else (a.param_steps or a.steps)
        # there is no view-dependent colour at SH 0: view_weight is 0 there
        weights = sorted({vw if a.sh_degree > 0 else 0.0 for vw in a.view_weight})
        for variant, vw, steps, seed, beta in itertools.product(variants, weights, steps_list, a.seeds, a.betas):
            fields = {**(sf_fields if model == "sfvae" else {**base, **PARAM[variant], "param_width": width}),
                      "view_weight": vw, "beta": beta, "steps": steps, "seed": seed}
            if not a.quick:
                fields.update(log_cadence(steps))
            run_id = (f"{model}-sh{a.sh_degree}-{variant}-vw{vw:g}-b{beta:g}-s{steps}{tag}"
                      + (f"-seed{seed}" if seed else ""))
            runs.append(Run(run_id, TrainConfig(**fields)))
    return runs if a.shard is None else runs[a.shard[0]::a.shard[1]]


# ------------------------------------------------------------------------------------------------ training
def is_finished(run_dir: Path, config: TrainConfig) -> bool:
    """Whether ``run_dir`` holds the final model of exactly ``config``, apart from the fields the trainer lets
    a resumed run change (logging cadence, device): those do not change the trajectory."""
    if not (run_dir / MODEL_FILE).is_file():
        return False
    saved = load_model(run_dir / MODEL_FILE)[1].get("train_config", {})
    mine = config.to_dict()
    return all(saved.get(k) == v for k, v in mine.items() if k not in _RUNTIME_FIELDS)


def train_runs(runs: list[Run], out: Path) -> None:
    for k, run in enumerate(runs, 1):
        run_dir = out / run.run_id
        head = f"[{k}/{len(runs)}] {run.run_id}"
        if is_finished(run_dir, run.config):
            print(f"{head}: finished, skipped", flush=True)
            continue
        latest = run_dir / "latest.json"
        start = json.loads(latest.read_text())["step"] if latest.is_file() else 0
        print(f"{head}: training {'from step ' + str(start) if start else 'from scratch'} to "
              f"{run.config.total_steps}", flush=True)
        t0 = time.perf_counter()
        # resume=True: a run killed at any moment continues from its committed checkpoint
        train(run.config, run_dir, resume=True, progress=sys.stderr.isatty())
        print(f"{head}: done in {time.perf_counter() - t0:.0f} s", flush=True)


# ------------------------------------------------------------------------------------------------ V
def load_v(a: argparse.Namespace) -> ValidationSet:
    import torch

    generated = validation_set(small=a.quick)
    if a.quick:  # a few hundred splats per scene: the smoke run exercises the code, not the numbers
        g = torch.Generator().manual_seed(0)
        generated = {k: v[torch.randperm(len(v), generator=g)[:QUICK_SCENE_SPLATS]] for k, v in
                     list(generated.items())[:2]}
    vset = build_validation_set(generated, DATA, a.val_dir, log=lambda m: print(m, flush=True))
    if a.quick:
        vset.scenes = {k: v[:QUICK_SCENE_SPLATS] for k, v in vset.scenes.items()}
        print(f"--quick: every V scene cut to its first {QUICK_SCENE_SPLATS} splats", flush=True)
    if not vset.scenes:
        raise SystemExit("V is empty: no validation scene could be built")
    return vset


def v_key(vset: ValidationSet, a: argparse.Namespace) -> str:
    """Identity of V and the measurement settings: a cached score counts only for the same key."""
    h = hashlib.sha256()
    for name in sorted(vset.scenes):
        s = vset.scenes[name]
        h.update(f"{name}|{len(s)}|{s.sh_degree}|".encode())
        h.update(s.means.double().sum().numpy().tobytes() + s.sh.double().abs().sum().numpy().tobytes())
    h.update(f"{a.views}|{a.robust_views}|{a.width}|{a.height}|{SIGMAS}|{a.quick}|{list(a.band_sh_std)}|"
             f"{a.sh_channel_corr}|{list(a.sh_spread_range)}".encode())
    return h.hexdigest()[:16]


def realistic_gaussians(sh_degree: int, a: argparse.Namespace):
    """V's second random set: the authors' distribution with the measured band spread (--band-sh-std)."""
    from splatfield.vae.data import GaussianDistribution, validation_splats

    dist = GaussianDistribution(band_sh_std=tuple(a.band_sh_std), sh_channel_corr=a.sh_channel_corr,
                                sh_spread_range=tuple(a.sh_spread_range))
    return validation_splats(64 if a.quick else REALISTIC_SIZE, sh_degree, REALISTIC_SEED, dist)


def cached_score(run_dir: Path, key: str) -> dict | None:
    """The run's ``v_eval.json`` if it was measured on V ``key`` with the model file now in the run, else None."""
    cache = run_dir / EVAL_FILE
    if not cache.is_file():
        return None
    cached = json.loads(cache.read_text())
    fresh = cached.get("v_key") == key and cached.get("model_sha256") == file_sha256(run_dir / MODEL_FILE)
    return cached if fresh else None


def score_run(run_dir: Path, vset: ValidationSet, key: str, a: argparse.Namespace) -> dict:
    """V scores of one finished run, measured (and cached in ``v_eval.json``) unless cached for ``key``."""
    import torch

    from splatfield.orbit import orbit_cameras
    from splatfield.vae import load
    from splatfield.vae.latent_space import robustness

    cached = cached_score(run_dir, key)
    if cached is not None:
        return cached
    cache = run_dir / EVAL_FILE
    model_sha = file_sha256(run_dir / MODEL_FILE)
    codec = load(run_dir)
    config = TrainConfig.from_json(run_dir / "config.json")
    scenes = {}
    for name, splats in vset.scenes.items():
        s = splats.with_sh_degree(config.sh_degree)  # the codec's degree: the score is the codec's, not the SH cut
        t0 = time.perf_counter()
        fid = robustness({"m": codec}, s, orbit_cameras(s, a.views, a.width, a.height), [0.0])["m"][0]
        rob = robustness({"m": codec}, s, orbit_cameras(s, a.robust_views, a.width, a.height), [0.0, *SIGMAS])["m"]
        scenes[name] = {"psnr": fid, "robust_psnr": rob, "loss_01": rob[0] - rob[1], "loss_03": rob[0] - rob[2],
                        "count": len(s), "seconds": time.perf_counter() - t0}
        print(f"    {name}: {fid:.2f} dB, loses {rob[0] - rob[1]:.2f} / {rob[0] - rob[2]:.2f} dB at sigma "
              f"{SIGMAS[0]} / {SIGMAS[1]}", flush=True)
    model, _ = load_model(run_dir / MODEL_FILE)
    random_v = evaluate(model, realistic_gaussians(config.sh_degree, a), config, torch.device("cpu"))
    result = {"v_key": key, "model_sha256": model_sha, "run": run_dir.name, "scenes": scenes,
              "fidelity": sum(v["psnr"] for v in scenes.values()) / len(scenes),
              "loss_01": sum(v["loss_01"] for v in scenes.values()) / len(scenes),
              "loss_03": sum(v["loss_03"] for v in scenes.values()) / len(scenes),
              "random_realistic": random_v, "skipped": vset.skipped,
              "settings": {"views": a.views, "robust_views": a.robust_views, "width": a.width, "height": a.height,
                           "sigmas": list(SIGMAS)}}
    with atomic_write(cache, "w") as f:
        json.dump(result, f, indent=1)
    return result


def score_runs(run_ids: list[str], out: Path, vset: ValidationSet, key: str, a: argparse.Namespace) -> None:
    for k, run_id in enumerate(run_ids, 1):
        run_dir = out / run_id
        head = f"[{k}/{len(run_ids)}] {run_id}"
        if not (run_dir / MODEL_FILE).is_file():
            print(f"{head}: not finished, not scored", flush=True)
            continue
        if cached_score(run_dir, key) is not None:
            print(f"{head}: already scored on this V", flush=True)
            continue
        print(f"{head}: scoring on V ({len(vset.scenes)} scenes)", flush=True)
        r = score_run(run_dir, vset, key, a)
        print(f"{head}: fidelity {r['fidelity']:.2f} dB, loss {r['loss_01']:.2f} / {r['loss_03']:.2f} dB", flush=True)


def finished_runs(out: Path, sh_degree: int, shard: tuple[int, int] | None) -> list[str]:
    """Every finished run of this degree under ``out`` (``--score-all``), sharded like the spec's runs."""
    ids = [p.name for p in sorted(out.iterdir()) if (p / MODEL_FILE).is_file()
           and TrainConfig.from_json(p / "config.json").sh_degree == sh_degree]
    return ids if shard is None else ids[shard[0]::shard[1]]


# ------------------------------------------------------------------------------------------------ report
def collect(out: Path, sh_degree: int, key: str) -> tuple[list[dict], list[str]]:
    """Rows of every run under ``out`` of this degree scored on this V, and the names of those that were not."""
    rows, stale = [], []
    for run_dir in sorted(p for p in out.iterdir() if p.is_dir() and (p / "config.json").is_file()):
        config = TrainConfig.from_json(run_dir / "config.json")
        if config.sh_degree != sh_degree:
            continue
        score = cached_score(run_dir, key) if (run_dir / MODEL_FILE).is_file() else None
        if score is None:
            stale.append(run_dir.name)
            continue
        with (run_dir / "log.csv").open(newline="") as f:
            log = list(csv.DictReader(f))
        variant = ("field" if config.model == "sfvae" else
                   "theta" if config.loss == "none" else "field" if config.theta_weight == 0 else "both")
        rv = score["random_realistic"]
        rows.append({"run": run_dir.name, "model": config.model, "variant": variant,
                     "view_weight": config.view_weight, "beta": config.beta, "steps": config.total_steps,
                     "seed": config.seed,
                     "samples": config.total_steps * config.batch_size,
                     "train_minutes": float(log[-1]["elapsed_s"]) / 60 if log else float("nan"),
                     "quiet_minutes": quiet_minutes(log, config.total_steps),
                     "fidelity_db": score["fidelity"], "loss_01_db": score["loss_01"], "loss_03_db": score["loss_03"],
                     "val_loss": last_val_loss(run_dir),
                     "realistic_w2": rv.get("w2", float("nan")),
                     "realistic_sh_r2_dc": rv.get("sh_r2_dc", float("nan")),
                     "realistic_sh_r2_rest": rv.get("sh_r2_rest", float("nan")),
                     "scenes": score["scenes"], "dir": run_dir})
    return rows, stale


QUIET_QUANTILE = 0.1


def quiet_minutes(log: list[dict], steps: int) -> float:
    """What the run's ``steps`` would take on a machine it had to itself: steps times the per-step time of its
    quietest logging intervals (the QUIET_QUANTILE quantile of the intervals' seconds per step; the quantile
    rather than the minimum, so that one short interval mis-timed does not set it). A run that shared the
    machine with other work for part of the time has an elapsed time that says more about that work than about
    the run; the wall-time comparison of PROTOCOL.md section 3 uses this instead."""
    points = [(int(r["step"]), float(r["elapsed_s"])) for r in log]
    rates = [(e1 - e0) / (s1 - s0) for (s0, e0), (s1, e1) in itertools.pairwise(points) if s1 > s0]
    if not rates:
        return float("nan")
    rates.sort()
    return rates[int(QUIET_QUANTILE * (len(rates) - 1))] * steps / 60


def recipe(row: dict) -> str:
    return f"{row['model']} {row['variant']} vw{row['view_weight']:g} S={row['steps']}"


def convergence_lines(rows: list[dict]) -> list[str]:
    """The doubling test for every (recipe but steps, beta) trained at S and 2S."""
    by = {(r["model"], r["variant"], r["view_weight"], r["beta"], r["seed"], r["steps"]): r for r in rows}
    lines = []
    for (model, variant, vw, beta, seed, steps), r in sorted(by.items()):
        r2 = by.get((model, variant, vw, beta, seed, 2 * steps))
        if r2 is None:
            continue
        d = doubling_converged(r["fidelity_db"], r2["fidelity_db"], r["val_loss"], r2["val_loss"])
        lines.append(f"| {model} {variant} vw{vw:g} beta {beta:g} seed {seed} | {steps} vs {2 * steps} | "
                     f"{d.score_gain_db:+.3f} | {-100 * d.loss_drop:+.2f}% | {'yes' if d.converged else 'no'} |")
    return lines


def noise_floor_lines(rows: list[dict]) -> list[str]:
    """Seed spread (sample std over seeds) of each recipe, beta and length trained with more than one seed."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((recipe(r), r["beta"]), []).append(r)
    lines = []
    for (rec, beta), rs in sorted(groups.items()):
        if len({r["seed"] for r in rs}) < 2:
            continue
        std = {k: statistics.stdev(r[k] for r in rs) for k in ("fidelity_db", "loss_01_db", "loss_03_db")}
        lines.append(f"| {rec} beta {beta:g} | {len(rs)} | {std['fidelity_db']:.3f} | {std['loss_01_db']:.3f} | "
                     f"{std['loss_03_db']:.3f} |")
    return lines


CSV_FIELDS = ("run", "model", "variant", "view_weight", "beta", "steps", "seed", "samples", "train_minutes",
              "quiet_minutes",
              "fidelity_db", "loss_01_db", "loss_03_db", "val_loss", "realistic_w2", "realistic_sh_r2_dc",
              "realistic_sh_r2_rest", "shipped")


def write_report(rows: list[dict], stale: list[str], vset: ValidationSet, docs: Path, a: argparse.Namespace,
                 command: str) -> None:
    from splatfield.imageio import save_image
    from splatfield.plots import xy_plot

    stem = f"beta_sweep_sh{a.sh_degree}"
    docs.mkdir(parents=True, exist_ok=True)
    selections = {}
    for model in sorted({r["model"] for r in rows}):
        mine = [r for r in rows if r["model"] == model]
        selections[model] = select_shipped([RunScore(r["run"], r["fidelity_db"], r["loss_01_db"], r["loss_03_db"])
                                            for r in mine])
    shipped = {s.run.name for s in selections.values()}
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_FIELDS, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({**{k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()},
                    "shipped": int(r["run"] in shipped)})
    with atomic_write(docs / f"{stem}.csv", "w") as f:
        f.write(buf.getvalue())

    series = {}
    for rec in sorted({recipe(r) for r in rows}):
        pts = sorted((r for r in rows if recipe(r) == rec), key=lambda r: r["beta"])
        series[rec] = ([r["loss_03_db"] for r in pts], [r["fidelity_db"] for r in pts])
    img = xy_plot(series, f"beta sweep, SH {a.sh_degree}: V fidelity vs PSNR lost at sigma 0.3 (beta grows along "
                  "each line)", "PSNR lost at sigma 0.3 (dB)", "V fidelity (dB)", size=(800, 480))
    save_image(img, docs / f"{stem}.png")

    keep = docs / "beta_sweep"
    for r in rows:  # PROTOCOL.md section 7: each run's val.csv and V scores are kept, its weights are not
        (keep / r["run"]).mkdir(parents=True, exist_ok=True)
        shutil.copyfile(r["dir"] / "val.csv", keep / r["run"] / "val.csv")
        shutil.copyfile(r["dir"] / EVAL_FILE, keep / r["run"] / EVAL_FILE)

    lines = [f"# Beta sweep, SH degree {a.sh_degree}\n",
             f"Command (from the repository root): `{command}`\n",
             f"Made by `benchmarks/beta_sweep.py` under docs/PROTOCOL.md sections 3-5 on {os.cpu_count()} CPU "
             f"cores{' (--quick smoke configuration: the numbers mean nothing)' if a.quick else ''}. Fidelity: "
             f"mean PSNR at sigma 0 over V's scenes ({a.views} orbit views at {a.width}x{a.height}); loss: PSNR lost "
             f"at latent noise sigma 0.1 / 0.3 ({a.robust_views} views), means over the same scenes.\n",
             "V: " + ", ".join(f"`{n}` ({len(s):,} splats)" for n, s in vset.scenes.items()) + ".\n"]
    if vset.files:
        lines.append("Files read (SHA-256): " + ", ".join(f"`{p}` {h[:16]}" for p, h in vset.files.items()) + ".\n")
    if vset.skipped:
        lines.append("Skipped (not present): " + "; ".join(vset.skipped) + ".\n")
    if any(n.startswith("gen/") for n in vset.scenes):
        lines.append("Caveat: the generated scenes' aggregate statistics were set from aggregates of the shared "
                     "scenes (PROTOCOL.md section 1).\n")
    lines += [f"![curve]({stem}.png)\n",
              "| run | V fidelity (dB) | loss sigma 0.1 | loss sigma 0.3 | val. loss | realistic W2 | "
              "realistic SH R^2 DC / 1-3 | train min | quiet min | shipped |",
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        lines.append(f"| {r['run']} | {r['fidelity_db']:.2f} | {r['loss_01_db']:.2f} | {r['loss_03_db']:.2f} | "
                     f"{r['val_loss']:.4g} | {r['realistic_w2']:.4g} | {r['realistic_sh_r2_dc']:.3f} / "
                     f"{r['realistic_sh_r2_rest']:.3f} | {r['train_minutes']:.1f} | {r['quiet_minutes']:.1f} | "
                     f"{'**yes**' if r['run'] in shipped else ''} |")
    lines += ["", f"Selection (section 5: highest V fidelity among runs losing < {MAX_LOSS_01_DB} dB at sigma 0.1 "
              f"and < {MAX_LOSS_03_DB} dB at 0.3):\n"]
    lines += [f"- {model}: {sel.note}" for model, sel in selections.items()]
    conv = convergence_lines(rows)
    if conv:
        lines += ["", "Doubling test (section 3: converged when 2S gains < 0.2 dB on V and < 2% validation loss):\n",
                  "| recipe | steps | V gain (dB) | val. loss change | converged |", "|---|---|---:|---:|---|", *conv]
    floor = noise_floor_lines(rows)
    if floor:
        lines += ["", "Noise floor (section 3: seed spread, sample std in dB; differences under twice it are ties):\n",
                  "| recipe | runs | fidelity | loss sigma 0.1 | loss sigma 0.3 |", "|---|---:|---:|---:|---:|", *floor]
    if stale:
        lines += ["", "Not in this report (unscored, or scored on another V): " + ", ".join(stale)]
    with atomic_write(docs / f"{stem}.md", "w") as f:
        f.write("\n".join(lines) + "\n")
    print(f"report: {docs / stem}.md, .csv, .png", flush=True)
    for model, sel in selections.items():
        print(f"shipped {model}: {sel.note}", flush=True)


# ------------------------------------------------------------------------------------------------ main
def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--models", default="sfvae,param", help="comma-separated: sfvae, param")
    p.add_argument("--sh-degree", type=int, default=0, choices=(0, 1, 2, 3))
    p.add_argument("--param-loss", default="theta", help=f"baseline loss variants, comma-separated: "
                   f"{', '.join(PARAM_VARIANTS)}")
    p.add_argument("--view-weight", default="0", help="view_weight grid (SH > 0 only), comma-separated")
    p.add_argument("--betas", default=None, help=f"default {','.join(f'{b:g}' for b in BETAS)} (1e-4,1e-2 with "
                   "--quick)")
    p.add_argument("--steps", default=None, help="SF-VAE steps, comma-separated (S,2S for the doubling test); "
                   "default 3200 (12,24 with --quick)")
    p.add_argument("--seeds", default="0", help="run seeds, comma-separated (the noise floor of section 3: 0,1,2 "
                   "at 800 steps, into its own --out)")
    p.add_argument("--param-steps", default=None, help="baseline steps, comma-separated (default: --steps)")
    p.add_argument("--batch-size", type=int, default=None, help="default 256 (16 with --quick)")
    p.add_argument("--band-sh-std", type=float, nargs=3, default=list(BAND_SH_STD))
    p.add_argument("--sh-channel-corr", type=float, default=SH_CHANNEL_CORR)
    p.add_argument("--sh-spread-range", type=float, nargs=2, default=list(SH_SPREAD_RANGE), metavar=("LO", "HI"),
                   help="each training Gaussian's bands 1-3 scaled by a log-uniform factor in [LO, HI]")
    p.add_argument("--pool-fraction", type=float, default=0.0,
                   help="share of each batch from the training halves of the fitted scenes in --val-dir")
    p.add_argument("--val-dir", type=Path, default=Path("runs/val"), help="fitted scenes temple.ply, figurine.ply")
    p.add_argument("--out", type=Path, default=None, help="run folders (default runs/sweep, runs/sweep-quick)")
    p.add_argument("--docs", type=Path, default=None,
                   help="report folder (default docs/benchmarks; with --quick the --out folder)")
    p.add_argument("--views", type=int, default=None, help="fidelity views (default 8; 2 with --quick)")
    p.add_argument("--robust-views", type=int, default=None, help="robustness views (default 4; 2 with --quick)")
    p.add_argument("--width", type=int, default=None, help="default 320 (64 with --quick)")
    p.add_argument("--height", type=int, default=None, help="default 240 (48 with --quick)")
    p.add_argument("--device", default="auto")
    p.add_argument("--shard", default=None, help="I/N: only every N-th run, starting at the I-th")
    p.add_argument("--skip-train", action="store_true", help="score and report the runs already trained")
    p.add_argument("--skip-eval", action="store_true", help="train only (no scoring, no report)")
    p.add_argument("--score-all", action="store_true",
                   help="score every finished run of --sh-degree under --out (sharded by --shard), not the spec's")
    p.add_argument("--report-only", action="store_true", help="= --skip-train --skip-eval")
    p.add_argument("--quick", action="store_true", help="tiny smoke configuration: a minute or two")
    a = p.parse_args(argv)
    a.models = [m.strip() for m in a.models.split(",") if m.strip()]
    bad = [m for m in a.models if m not in ("sfvae", "param")]
    a.param_loss = [v.strip() for v in a.param_loss.split(",") if v.strip()]
    bad += [v for v in a.param_loss if v not in PARAM_VARIANTS]
    if bad:
        p.error(f"unknown model or loss variant: {', '.join(bad)}")
    try:
        a.view_weight = _floats(a.view_weight)
        a.betas = _floats(a.betas) if a.betas else ([1e-4, 1e-2] if a.quick else list(BETAS))
        a.steps = _ints(a.steps) if a.steps else ([12, 24] if a.quick else [3200])
        a.param_steps = _ints(a.param_steps) if a.param_steps else None
        a.seeds = _ints(a.seeds)
    except ValueError as e:
        p.error(f"--view-weight, --betas, --steps, --param-steps and --seeds take comma-separated numbers ({e})")
    if a.shard is not None:
        i, _, n = a.shard.partition("/")
        if not (i.isdigit() and n.isdigit() and 0 <= int(i) < int(n)):
            p.error(f"--shard must be I/N with 0 <= I < N, got {a.shard!r}")
        a.shard = (int(i), int(n))
    a.views = a.views or (2 if a.quick else 8)
    a.robust_views = a.robust_views or (2 if a.quick else 4)
    a.width = a.width or (64 if a.quick else 320)
    a.height = a.height or (48 if a.quick else 240)
    a.out = a.out or Path("runs/sweep-quick" if a.quick else "runs/sweep")
    a.docs = a.docs or (a.out if a.quick else REPO / "docs" / "benchmarks")
    if a.report_only:
        a.skip_train = a.skip_eval = True
    return a


def main(argv: list[str] | None = None) -> None:
    import torch

    a = parse_args(argv)
    command = "python benchmarks/beta_sweep.py " + " ".join(shlex.quote(x) for x in (argv or sys.argv[1:]))
    print(command, flush=True)
    print(f"torch threads: {torch.get_num_threads()}; runs in {a.out}, report in {a.docs}", flush=True)
    pool = write_training_pool(a.val_dir, a.out / "pool", DATA) if a.pool_fraction > 0 else []
    if a.pool_fraction > 0 and not pool:
        print(f"no fitted scenes in {a.val_dir}: training on random Gaussians only", flush=True)
    runs = build_runs(a, pool)
    print(f"{len(runs)} runs: " + ", ".join(r.run_id for r in runs), flush=True)
    a.out.mkdir(parents=True, exist_ok=True)
    if not a.skip_train:
        train_runs(runs, a.out)
    if a.skip_eval and not a.report_only:
        return  # training only: V and the report wait for a later call
    vset = load_v(a)
    key = v_key(vset, a)
    if not a.skip_eval:
        ids = finished_runs(a.out, a.sh_degree, a.shard) if a.score_all else [r.run_id for r in runs]
        score_runs(ids, a.out, vset, key, a)
    rows, stale = collect(a.out, a.sh_degree, key)
    if not rows:
        print("no scored runs to report yet", flush=True)
        return
    write_report(rows, stale, vset, a.docs, a, command)
    bad = [r["run"] for r in rows if not math.isfinite(r["fidelity_db"])]
    if bad:
        print(f"warning: non-finite fidelity for {', '.join(bad)}", flush=True)


if __name__ == "__main__":
    main()
