"""The fitting bars: templeSparseRing and figurine_colmap fitted with `splatfield fit` at the default settings, and
the time per step (render / backward / optimiser) at 320x240 and 640x480 for 50k and 200k splats, with the
rasteriser on every core and on one thread.

Usage: python benchmarks/bench_fit.py [PART ...] [--report-only] [--keep DIR]
       (parts: steps, temple, figurine; default all)

Each part's results go to docs/fit/results.json (a part rerun replaces only its own entry), its figures to
docs/fit/; the section between docs/FIT.md's bench_fit markers is rebuilt from every result present and
printed. The bar scenes are evaluation data: no setting was chosen on them (benchmarks/fit_validation.py holds
the validation runs). Timings are wall times on a machine shared with other developers: the load average
beside each says how shared.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import splatfield  # noqa: F401  (first: its OpenMP wait policy must precede torch)

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
DOCS = REPO / "docs"
FIGS = DOCS / "fit"
RESULTS = FIGS / "results.json"
DATA = Path(os.environ.get("SPLATFIELD_DATA", REPO.parent / "shared" / "data"))

BARS = {
    "temple": {"data": "multiview/templeSparseRing", "args": ["--downscale", "2"], "minutes": 15,
               "psnr": 24.0, "lpips": 0.15, "title": "templeSparseRing at 320x240"},
    "figurine": {"data": "multiview/figurine_colmap", "args": ["--downscale", "4"], "minutes": 30,
                 "psnr": 20.0, "lpips": None, "title": "figurine_colmap at a quarter of its resolution"},
}
BEGIN, END = "<!-- bench_fit:begin -->", "<!-- bench_fit:end -->"
STEP_SIZES = ((320, 240), (640, 480))
STEP_SPLATS = (50_000, 200_000)


def _load() -> dict:
    return json.loads(RESULTS.read_text()) if RESULTS.is_file() else {}


def _store(key: str, value: dict) -> None:
    results = _load()
    results[key] = value
    FIGS.mkdir(parents=True, exist_ok=True)
    tmp = RESULTS.with_suffix(".tmp")
    tmp.write_text(json.dumps(results, indent=1))
    tmp.replace(RESULTS)


def _machine() -> str:
    return f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"


# ---------------------------------------------------------------------------------------------- bars
def run_bar(name: str, keep: Path | None = None) -> None:
    """Fit one bar scene; ``keep`` (a folder) receives the fitted scene and its fit folder instead of deletion."""
    bar = BARS[name]
    work = Path(tempfile.mkdtemp(prefix=f"bench-fit-{name}-"))
    scene = work / f"{name}.ply"
    cmd = [sys.executable, "-m", "splatfield", "fit", str(DATA / bar["data"]), str(scene), *bar["args"]]
    shown = f"splatfield fit $SPLATFIELD_DATA/{bar['data']} {name}.ply {' '.join(bar['args'])}"
    load_before = os.getloadavg()
    t = time.perf_counter()
    res = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": str(REPO / "src")})
    wall = time.perf_counter() - t
    load_after = os.getloadavg()
    if res.returncode != 0:
        raise SystemExit(f"{shown} failed:\n{res.stderr[-3000:]}")
    folder = work / f"{name}_fit"
    summary = json.loads((folder / "eval.json").read_text())
    for fig in ("curves.png", "test_views.png"):
        shutil.copyfile(folder / fig, FIGS / f"{name}_{fig}")
    eval_cmd = [sys.executable, "-m", "splatfield", "eval", str(scene), str(DATA / bar["data"]), *bar["args"],
                "--json"]
    check = json.loads(subprocess.run(eval_cmd, cwd=REPO, capture_output=True, text=True, check=True,
                                      env={**os.environ, "PYTHONPATH": str(REPO / "src")}).stdout)
    _store(name, {"command": shown, "wall_s": round(wall, 1), "load_before": load_before,
                  "load_after": load_after, "summary": summary, "eval_psnr": check["psnr"],
                  "date": datetime.date.today().isoformat(), "machine": _machine()})
    if keep is not None:
        keep.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(scene, keep / scene.name)
        shutil.copytree(folder, keep / folder.name, dirs_exist_ok=True)
    shutil.rmtree(work, ignore_errors=True)


# ---------------------------------------------------------------------------------------------- steps
def _step_times(n: int, width: int, height: int, threads: int, steps: int = 12, warm: int = 4) -> dict:
    """Mean seconds of the render (+ loss), backward and optimiser (+ densification) phases of fitting steps from a
    capture-like scene of ``n`` splats (the state of a fit late in training), at SH degree 3."""
    import numba
    import torch
    from validation_scenes import capture_like

    from splatfield.fit import FitConfig, load_dataset
    from splatfield.fit import trainer as T
    from splatfield.fit.images import ViewImages
    from splatfield.fit.init import WorldFrame
    from splatfield.fit.params import GaussianParameters
    from splatfield.fit.synthetic import ring_cameras, write_dataset

    scene = capture_like(n, 3, seed=5)
    root = Path(tempfile.mkdtemp(prefix="bench-fit-steps-"))
    write_dataset(scene, ring_cameras(scene, 4, width, height), root, "colmap")
    ds = load_dataset(root)
    config = FitConfig(iterations=10**6, max_splats=n, refine_start=10**6, sh_interval=1, coarse_levels=0,
                       downscale=1)
    frame = WorldFrame.of_cameras(ds.cameras)
    s = T._Setup(config, torch.device("cpu"), list(range(len(ds))), [], ViewImages(ds, 1), frame, (0.0, 0.0, 0.0))
    local = frame.splats_from_world(scene)
    tensors = {"means": local.means, "quats": local.quats, "log_scales": local.log_scales,
               "opacity_logits": local.opacity_logits.clamp(-20, 20), "sh_dc": local.sh[:, :1],
               "sh_rest": local.sh[:, 1:]}
    params = GaussianParameters(tensors, T._lrs(config))
    strategy = config.make_strategy(T.SCENE_SCALE)
    g = torch.Generator().manual_seed(0)
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        stats = [T._train_step(params, strategy, s, 3 + k, k % len(ds), g)[0] for k in range(steps)][warm:]
    finally:
        numba.set_num_threads(before)
        shutil.rmtree(root, ignore_errors=True)
    mean = {k: sum(getattr(x, k) for x in stats) / len(stats) for k in ("forward_s", "backward_s", "optim_s")}
    return {**{k: round(v, 4) for k, v in mean.items()}, "total_s": round(sum(mean.values()), 4)}


def run_steps() -> None:
    import numba
    import torch

    rows = []
    for width, height in STEP_SIZES:
        for n in STEP_SPLATS:
            load = os.getloadavg()[0]
            cores = _step_times(n, width, height, numba.config.NUMBA_NUM_THREADS)
            one = _step_times(n, width, height, 1)
            rows.append({"width": width, "height": height, "splats": n, "all_cores": cores, "one_thread": one,
                         "load": round(load, 2), "load_after": round(os.getloadavg()[0], 2)})
    _store("steps", {"rows": rows, "numba_threads": numba.config.NUMBA_NUM_THREADS,
                     "torch_threads": torch.get_num_threads(), "date": datetime.date.today().isoformat(),
                     "machine": _machine()})


# ---------------------------------------------------------------------------------------------- report
def _verdict(ok: bool) -> str:
    return "met" if ok else "**not met**"


def report() -> str:
    results = _load()
    lines = ["## Results", "",
             "Everything in this section comes from `python benchmarks/bench_fit.py` (it rewrites the section). The "
             "bar scenes are evaluation data: the defaults were chosen on generated validation scenes "
             "(`benchmarks/fit_validation.py`, *Validation* below), never on them.", ""]
    for name, bar in BARS.items():
        r = results.get(name)
        lines += [f"### {bar['title']}", ""]
        if r is None:
            lines += ["Not measured yet (`python benchmarks/bench_fit.py " + name + "`).", ""]
            continue
        s = r["summary"]
        test, train = s["test"], s["train"]
        minutes = r["wall_s"] / 60
        ok_psnr = test["psnr"] >= bar["psnr"]
        ok_time = minutes <= bar["minutes"]
        lines += [f"`{r['command']}` ({r['date']}, {r['machine']}; load average {r['load_before'][0]:.1f} before, "
                  f"{r['load_after'][0]:.1f} / {r['load_after'][1]:.1f} / {r['load_after'][2]:.1f} after)", "",
                  "| | views | PSNR (dB) | SSIM | LPIPS |", "|---|---|---|---|---|",
                  f"| held out | {len(test['views'])} | {test['psnr']:.2f} | {test['ssim']:.4f} | "
                  f"{test['lpips']:.4f} |",
                  f"| training | {len(train['views'])} | {train['psnr']:.2f} | {train['ssim']:.4f} | "
                  f"{train['lpips']:.4f} |", "",
                  f"Wall time {r['wall_s']:.0f} s ({minutes:.1f} min, the whole command: loading, fitting, final "
                  f"evaluation and report) for {s['iterations']} steps, {s['n_splats']:,} splats at the end; time "
                  f"per step at full resolution: render + loss {s['time_per_step_s']['forward_s']:.3f} s, backward "
                  f"{s['time_per_step_s']['backward_s']:.3f} s, optimiser + densification "
                  f"{s['time_per_step_s']['optim_s']:.3f} s. `splatfield eval` of the written scene: held-out PSNR "
                  f"{r['eval_psnr']:.2f} dB.", "",
                  f"Bar: held-out PSNR >= {bar['psnr']} dB {_verdict(ok_psnr)}"
                  + (f", LPIPS <= {bar['lpips']} {_verdict(test['lpips'] <= bar['lpips'])}" if bar["lpips"] else "")
                  + f", within {bar['minutes']} min {_verdict(ok_time)}.", "",
                  f"![curves](fit/{name}_curves.png)", "", f"![test views](fit/{name}_test_views.png)", ""]
        lines += ["Held-out views: " + ", ".join(f"{v['name']} {v['psnr']:.2f} dB" for v in test["views"]) + ".", ""]
    steps = results.get("steps")
    lines += ["### Time per step", ""]
    if steps is None:
        lines += ["Not measured yet (`python benchmarks/bench_fit.py steps`).", ""]
    else:
        lines += [f"`python benchmarks/bench_fit.py steps` ({steps['date']}, {steps['machine']}; numba "
                  f"{steps['numba_threads']} threads, torch {steps['torch_threads']}). One fitting step (render + "
                  "L1/SSIM loss, backward, Adam + the default strategy's gradient statistics) from a capture-like "
                  "scene of N splats at SH degree 3, mean of 8 steps after 4 warm-up steps; 'one thread' runs the "
                  "same step with `numba.set_num_threads(1)`.", "",
                  "| image | splats | render + loss s | backward s | optimiser s | step s | step s, rasteriser on 1 "
                  "thread | speed-up | load |", "|---|---|---|---|---|---|---|---|---|"]
        for row in steps["rows"]:
            a, o = row["all_cores"], row["one_thread"]
            lines.append(f"| {row['width']}x{row['height']} | {row['splats']:,} | {a['forward_s']:.3f} | "
                         f"{a['backward_s']:.3f} | {a['optim_s']:.3f} | {a['total_s']:.3f} | {o['total_s']:.3f} | "
                         f"{o['total_s'] / a['total_s']:.2f}x | {row['load']:.1f} |")
        lines.append("")
    validation = DOCS / "fit" / "validation.md"
    if validation.is_file():
        lines += [validation.read_text().strip().replace("## Validation", "### Validation", 1), ""]
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    # no `choices`: argparse checks an empty `nargs="*"` list against them and refuses it
    p.add_argument("parts", nargs="*", help="steps, " + ", ".join(BARS) + " (default: all)")
    p.add_argument("--report-only", action="store_true")
    p.add_argument("--keep", type=Path, help="a folder for the fitted scenes (validation data for issue 14)")
    a = p.parse_args()
    unknown = set(a.parts) - {"steps", *BARS}
    if unknown:
        p.error(f"unknown parts {sorted(unknown)}; parts: steps, {', '.join(BARS)}")
    sys.path.insert(0, str(HERE))
    FIGS.mkdir(parents=True, exist_ok=True)
    if not a.report_only:
        for part in a.parts or ["steps", *BARS]:
            run_steps() if part == "steps" else run_bar(part, a.keep)
    text = report()
    doc = DOCS / "FIT.md"
    before, rest = doc.read_text().split(BEGIN, 1)
    _, after = rest.split(END, 1)
    tmp = doc.with_suffix(".tmp")
    tmp.write_text(f"{before}{BEGIN}\n{text}\n{END}{after}")
    tmp.replace(doc)
    print(text)


if __name__ == "__main__":
    main()
