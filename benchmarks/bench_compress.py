"""The .sfz codec against splat-transform's SOG and SPZ and the compressed PLY, on the shared scenes and on
generated validation scenes: bytes, fidelity (`splatfield compare` of the decoded scene against the original:
8 orbit views, 640x480) and times; one rate-distortion plot per scene (docs/compression/rd_<scene>.png).

Every number comes from the command printed beside it, run as a subprocess (times are wall times of the whole
command, Python start-up included). Usage:

    python benchmarks/bench_compress.py [--scenes biker tile_lod1 ...] [--no-finetune] [--quick] [--resume]
                                        [--redo small|balanced|high|balanced_ft500 ...]

Results are saved after every scene (docs/compression/results.json); ``--resume`` keeps the scenes already
there instead of measuring them again (a run cut short by something else goes on where it stopped; the
environment variable BENCH_RESUME=1 does the same for `benchmarks/run_all.py compress`). SPLAT_TRANSFORM may
point at a splat-transform executable elsewhere than node_modules/.bin. ``--resume --redo small`` measures the
small rows of the saved scenes again and keeps the rest (after a change to that preset alone).

The issue's bars: balanced >= 45 dB, LPIPS <= 0.005, <= 0.7x SOG's bytes; small >= 38 dB, LPIPS <= 0.02,
<= 0.35x SOG; high: fidelity >= SOG's at <= SOG's bytes; biker compresses in <= 60 s (no fine-tuning),
decodes in <= 3 s, and with --finetune 500 in <= 15 min.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from _commands import measure_scenes, run_timed, splatfield_timed  # noqa: E402

DATA = Path(os.environ.get("SPLATFIELD_DATA", ROOT.parent / "shared" / "data")) / "scenes"
OUT = ROOT / "docs" / "compression"
# splat-transform from the repository's npm install, or wherever SPLAT_TRANSFORM points
ST = Path(os.environ.get("SPLAT_TRANSFORM", ROOT / "node_modules" / ".bin" / "splat-transform"))
SHARED = {"biker": "biker.compressed.ply", "tile_lod1": "tile_lod1_sh3.ply", "tile_lod2": "tile_lod2_sh3.ply",
          "fruit_drops": "fruit_drops_sh3.ply"}
SWEEP = (35.0, 40.0, 50.0, 55.0)


def _compare(original: Path, decoded: Path) -> dict:
    out, _ = splatfield_timed(["compare", str(original), str(decoded), "--json"])
    return json.loads(out)


def _name(p: Path) -> str:
    return p.name


def measure_ours(src: Path, work: Path, label: str, options: list[str]) -> dict:
    dst = work / f"{label}.sfz"
    out, dt = splatfield_timed(["compress", str(src), str(dst), *options, "--json"])
    r = json.loads(out)
    back = work / f"{label}.ply"
    _, dt_dec = splatfield_timed(["convert", str(dst), str(back)])
    import splatfield as sf

    t = time.perf_counter()
    sf.load(dst)
    decode_s = time.perf_counter() - t
    cmp = _compare(src, back)  # the bar's measurement, from the files alone
    return {"label": label, "command": f"splatfield compress {_name(src)} {label}.sfz {' '.join(options)}",
            "bytes": r["bytes"], "psnr": cmp["psnr"], "ssim": cmp["ssim"], "lpips": cmp["lpips"],
            "reported_psnr": r["psnr"], "kept": r["kept_splats"], "quality": r["quality"], "seconds": dt,
            "convert_seconds": dt_dec, "decode_seconds": decode_s, "probes": len(r["probes"])}


def measure_peer(src: Path, work: Path, fmt: str) -> dict:
    enc = work / f"peer.{fmt}"
    args = [str(ST), *(["-g", "cpu"] if fmt == "sog" else []), "-w", str(src), str(enc)]
    shown = f"splat-transform {'-g cpu ' if fmt == 'sog' else ''}-w {_name(src)} peer.{fmt}"
    _, dt = run_timed(args, shown)
    decoded = enc if fmt == "compressed.ply" else work / f"peer_{fmt}.ply"
    if fmt != "compressed.ply":
        run_timed([str(ST), "-w", str(enc), str(decoded)], f"splat-transform -w peer.{fmt} peer_{fmt}.ply")
    cmp = _compare(src, decoded)
    return {"label": {"sog": "SOG", "spz": "SPZ", "compressed.ply": "compressed PLY"}[fmt],
            "command": f"{shown}; splatfield compare {_name(src)} <decoded>", "bytes": enc.stat().st_size,
            "psnr": cmp["psnr"], "ssim": cmp["ssim"], "lpips": cmp["lpips"], "seconds": dt}


def bench_scene(name: str, src: Path, count: int, args) -> dict:
    rows: list[dict] = []

    def log() -> None:
        r = rows[-1]
        print(f"  {name}: {r['label']}: {r['bytes']:,} bytes, {r['psnr']:.2f} dB, LPIPS {r['lpips']:.4f}, "
              f"{r['seconds']:.1f} s", file=sys.stderr, flush=True)

    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for fmt in ("sog", "spz", "compressed.ply"):
            rows.append(measure_peer(src, work, fmt))
            log()
        for preset in ("small", "balanced", "high"):
            rows.append(measure_ours(src, work, preset, ["--preset", preset]))
            log()
        for target in () if args.quick else SWEEP:
            rows.append(measure_ours(src, work, f"target_{target:g}", ["--target-psnr", f"{target:g}"]))
            log()
        if not args.quick:
            rows.append(measure_ours(src, work, "latent", ["--codec", "latent"]))
            log()
        if args.finetune and name in args.finetune_scenes:
            rows.append(measure_ours(src, work, "balanced_ft500", REDO_ARGS["balanced_ft500"]))
            log()
    return {"scene": name, "file": src.name, "splats": count, "input_bytes": src.stat().st_size, "rows": rows}


PRESET_LABELS = ("small", "balanced", "high")
# the rows ``--redo`` can measure again, with their arguments
REDO_ARGS = {**{p: ["--preset", p] for p in PRESET_LABELS},
             "balanced_ft500": ["--preset", "balanced", "--finetune", "500"]}


def remeasure(res: dict, src: Path, presets: list[str]) -> dict:
    """``res`` (a saved scene) with its rows of ``presets`` measured again, the others kept: for a change to
    those presets alone."""
    rows = list(res["rows"])
    with tempfile.TemporaryDirectory() as tmp:
        for i, r in enumerate(rows):
            if r["label"] in presets:
                rows[i] = measure_ours(src, Path(tmp), r["label"], REDO_ARGS[r["label"]])
                print(f"  {res['scene']}: {r['label']} again: {rows[i]['bytes']:,} bytes, {rows[i]['psnr']:.2f} dB",
                      file=sys.stderr, flush=True)
    return {**res, "rows": rows, "measured_again": sorted({*presets, *res.get("measured_again", [])})}


def _bars(results: list[dict]) -> None:
    """One line per scene and preset: the issue's bar, the measured figures, met or missed."""
    print("\n### The bars\n")
    print("| scene | preset | bar | measured | met |")
    print("|---|---|---|---|---|")
    for res in results:
        rows = {r["label"]: r for r in res["rows"]}
        sog = rows["SOG"]
        for preset, psnr, lpips, ratio in (("small", 38.0, 0.02, 0.35), ("balanced", 45.0, 0.005, 0.7)):
            r = rows[preset]
            x = r["bytes"] / sog["bytes"]
            ok = r["psnr"] >= psnr and r["lpips"] <= lpips and x <= ratio
            print(f"| {res['scene']} | {preset} | >= {psnr:g} dB, LPIPS <= {lpips:g}, <= {ratio:g}x SOG | "
                  f"{r['psnr']:.2f} dB, LPIPS {r['lpips']:.4f}, {x:.3f}x SOG | {'yes' if ok else '**no**'} |")
        r = rows["high"]
        ok = r["psnr"] >= sog["psnr"] and r["bytes"] <= sog["bytes"]
        print(f"| {res['scene']} | high | >= SOG's {sog['psnr']:.2f} dB, <= SOG's {sog['bytes']:,} bytes | "
              f"{r['psnr']:.2f} dB, {r['bytes']:,} bytes ({r['bytes'] / sog['bytes']:.3f}x) | "
              f"{'yes' if ok else '**no**'} |")
    for res in results:
        if res["scene"] != "biker":
            continue
        rows = {r["label"]: r for r in res["rows"]}
        b = rows["balanced"]
        print(f"\nSpeed (biker, {res['splats']:,} splats): `{b['command']}` {b['seconds']:.1f} s wall (bar 60 s; "
              f"fidelity report included); decoding (`sf.load` of the .sfz) {b['decode_seconds']:.2f} s (bar 3 s), "
              f"`splatfield convert` to PLY {b['convert_seconds']:.1f} s wall.")
        if "balanced_ft500" in rows:
            f = rows["balanced_ft500"]
            print(f"With `--finetune 500`: {f['seconds']:.0f} s wall (bar 15 min), {f['bytes']:,} bytes, "
                  f"{f['psnr']:.2f} dB, LPIPS {f['lpips']:.4f}.")


def report(results: list[dict]) -> None:
    from splatfield.compress.result import ply_bytes
    from splatfield.imageio import save_image
    from splatfield.plots import xy_plot

    OUT.mkdir(parents=True, exist_ok=True)
    print("All fidelity figures: `splatfield compare ORIGINAL DECODED --json` (8 orbit views at 640x480, framed on "
          "the original); .sfz files decoded with `splatfield convert X.sfz X.ply`. Times are wall times of the "
          f"command on a machine shared with other developers ({os.cpu_count()} cores). Command lines: "
          f"{shlex.quote('python benchmarks/bench_compress.py')} runs them all.")
    for res in results:
        rows, n = res["rows"], res["splats"]
        sog = next(r for r in rows if r["label"] == "SOG")
        print(f"\n### {res['scene']} ({res['file']}, {n:,} splats, input {res['input_bytes']:,} bytes)\n")
        if res.get("measured_again"):
            print(f"Rows {', '.join(res['measured_again'])} measured again (`--resume --redo ...`) after a change to "
                  "those presets alone; the other rows come from the earlier full run.\n")
        print("| codec | bytes | bytes/splat | x SOG | PSNR (dB) | SSIM | LPIPS | encode s | decode s | command |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        for r in rows:
            dec = f"{r['decode_seconds']:.2f}" if "decode_seconds" in r else ""
            print(f"| {r['label']} | {r['bytes']:,} | {r['bytes'] / n:.2f} | {r['bytes'] / sog['bytes']:.3f} | "
                  f"{r['psnr']:.2f} | {r['ssim']:.4f} | {r['lpips']:.4f} | {r['seconds']:.1f} | {dec} | "
                  f"`{r['command']}` |")
        print(f"\nPLY of the same scene (graphdeco layout): {ply_bytes(n, 3 if 'sh3' in res['file'] else 0):,}"
              " bytes.")
        ours = sorted((r for r in rows if r["label"].startswith(("target", "small", "balanced", "high"))
                       and "ft" not in r["label"]), key=lambda r: r["bytes"])
        series = {"splatfield .sfz": ([r["bytes"] / n for r in ours], [r["psnr"] for r in ours])}
        for r in rows:
            if r["label"] in ("SOG", "SPZ", "compressed PLY", "latent", "balanced_ft500"):
                series[r["label"]] = ([r["bytes"] / n], [r["psnr"]])
        img = xy_plot(series, f"{res['scene']}: rate-distortion (compare, 8 views 640x480)", "bytes per splat",
                      "PSNR (dB)", size=(720, 440))
        save_image(img, OUT / f"rd_{res['scene']}.png")
        print(f"\n![rate-distortion, {res['scene']}](../compression/rd_{res['scene']}.png)")
    _bars([r for r in results if r["scene"] in SHARED])


def validation_files(work: Path) -> dict[str, Path]:
    from validation_scenes import capture_like

    import splatfield as sf
    from splatfield.example import example_scene

    scenes = {"val_capture_sh0": capture_like(60000, 0, seed=21), "val_capture_sh3": capture_like(10000, 3, seed=22),
              "val_example_sh0": example_scene(0, seed=5)}
    out = {}
    for name, s in scenes.items():
        out[name] = work / f"{name}.ply"
        sf.save(s, out[name])
    return out


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--scenes", nargs="*", default=[*SHARED, "validation"])
    p.add_argument("--quick", action="store_true", help="presets only (no sweep, no latent)")
    p.add_argument("--no-finetune", dest="finetune", action="store_false")
    p.add_argument("--finetune-scenes", nargs="*", default=["biker", "fruit_drops"])
    p.add_argument("--resume", action="store_true", help="keep the scenes already in results.json")
    p.add_argument("--report-only", action="store_true", help="print the report of results.json, measure nothing")
    p.add_argument("--redo", nargs="+", default=[], choices=list(REDO_ARGS),
                   help="with --resume: measure these presets' rows of the saved scenes again, keep the others")
    args = p.parse_args()
    if not ST.exists():
        print(f"skipped: {ST} not found (npm install)")
        return
    import splatfield as sf

    saved = OUT / "results.json"
    if args.report_only:
        report(json.loads(saved.read_text()))
        return
    resume = args.resume or os.environ.get("BENCH_RESUME") == "1"
    with tempfile.TemporaryDirectory() as keep:
        files = {k: DATA / v for k, v in SHARED.items() if k in args.scenes and (DATA / v).exists()}
        if "validation" in args.scenes:
            files |= validation_files(Path(keep))

        def measure(name: str, path: Path, previous: dict | None) -> dict:
            if previous is None:
                return bench_scene(name, path, len(sf.load(path)), args)
            return remeasure(previous, path, args.redo) if args.redo else previous

        results = measure_scenes(files, saved, resume, measure)
    report(results)


if __name__ == "__main__":
    main()
