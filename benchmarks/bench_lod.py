"""Decimation and level of detail against splat-transform 3.7 and pruning, on the shared scenes and on generated
scenes that no design choice was made on; writes the figures into docs/LOD.md (between its bench_lod markers).

For every scene and for 50%, 25% and 10% of its splats (n = the rounded count, the same for every method):

- ours: `splatfield lod decimate SRC OUT.ply n`, and the same with `--finetune 200`;
- splat-transform: `splat-transform -g cpu -w SRC -d n OUT.ply` (its default, uniform decimation) and
  `... --decimate-adaptive n ...` (its other mode, reported so that it gets its best);
- pruning to n by opacity (the n most opaque) and by significance (LightGaussian's score,
  splatfield.compress.significance, over its 24 default orbit views), written as PLY in-process.

Fidelity: `splatfield compare SRC OUT.ply --json` (8 orbit views at 640x480, framed on the original). Times are
wall times of the whole command, Python / node start-up included, on a machine shared with other developers:
upper bounds. The level-of-detail rows time `splatfield lod build SRC T.lod` and cut the tree for compare's
cameras (`splatfield lod cut T.lod CUT.ply --cameras cams.json --tau PX`), measured with the same compare.

    python benchmarks/bench_lod.py [--scenes biker tile_lod1 ... validation] [--resume [--redo-ours]]
                                   [--report-only]

Results are saved after every scene (docs/lod/results.json); ``--resume`` keeps the scenes already there
(``--redo-ours`` measures our rows of them again and keeps the peers', after a change to decimation alone).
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
OUT = ROOT / "docs" / "lod"
DOC = ROOT / "docs" / "LOD.md"
BEGIN, END = "<!-- bench_lod:begin -->", "<!-- bench_lod:end -->"
ST = Path(os.environ.get("SPLAT_TRANSFORM", ROOT / "node_modules" / ".bin" / "splat-transform"))
SHARED = {"biker": "biker.compressed.ply", "tile_lod1": "tile_lod1_sh3.ply", "tile_lod2": "tile_lod2_sh3.ply",
          "fruit_drops": "fruit_drops_sh3.ply"}
FRACTIONS = (0.5, 0.25, 0.1)
FINETUNE_STEPS = 200
TAUS = (16.0, 32.0, 64.0, 128.0)


def _compare(src: Path, out: Path) -> dict:
    text, _ = splatfield_timed(["compare", str(src), str(out), "--json"])
    r = json.loads(text)
    return {"psnr": r["psnr"], "ssim": r["ssim"], "lpips": r["lpips"]}


def _count(path: Path) -> int:
    import splatfield as sf

    return len(sf.load(path))


def measure_fraction(name: str, src: Path, work: Path, total: int, f: float, scores: dict) -> list[dict]:
    import numpy as np
    import torch

    import splatfield as sf

    n = int(round(f * total))
    rows = []

    def add(label: str, out: Path, command: str, seconds: float | None) -> None:
        got = _count(out)
        if got != n:
            raise RuntimeError(f"{command} wrote {got} splats, not {n}")
        rows.append({"fraction": f, "count": n, "label": label, "command": command, "seconds": seconds,
                     **_compare(src, out)})
        r = rows[-1]
        print(f"  {name} {f:.0%} {label}: {r['psnr']:.2f} dB, {seconds or 0:.1f} s", file=sys.stderr, flush=True)

    out = work / f"ours_{n}.ply"
    _, dt = splatfield_timed(["lod", "decimate", str(src), str(out), str(n)])
    add("splatfield lod decimate", out, f"splatfield lod decimate {src.name} out.ply {n}", dt)
    rows.append(measure_finetuned(name, src, work, n, f))
    for mode in ("-d", "--decimate-adaptive"):
        out = work / f"st{mode}_{n}.ply"
        shown = f"splat-transform -g cpu -w {src.name} {mode} {n} out.ply"
        _, dt = run_timed([str(ST), "-g", "cpu", "-w", str(src), mode, str(n), str(out)], shown)
        add(f"splat-transform {mode}", out, shown, dt)
    scene = sf.load(src)
    for label, score in (("opacity pruning", scene.opacity_logits.numpy()), ("significance pruning", scores["sig"])):
        out = work / f"prune_{n}.ply"
        keep = torch.from_numpy(np.sort(np.argsort(-np.asarray(score, dtype=np.float64), kind="stable")[:n]).copy())
        sf.save(scene[keep], out)
        add(label, out, f"keep the {n} highest by {label.split()[0]} (python, in this script)", None)
    return rows


FINETUNED = f"splatfield lod decimate --finetune {FINETUNE_STEPS}"


def measure_finetuned(name: str, src: Path, work: Path, n: int, f: float) -> dict:
    """Ours with the self-distillation refinement, as a row like measure_fraction's."""
    out = work / f"ours_ft_{n}.ply"
    _, dt = splatfield_timed(["lod", "decimate", str(src), str(out), str(n), "--finetune", str(FINETUNE_STEPS)])
    if (got := _count(out)) != n:
        raise RuntimeError(f"lod decimate --finetune wrote {got} splats, not {n}")
    row = {"fraction": f, "count": n, "label": FINETUNED, "seconds": dt, **_compare(src, out),
           "command": f"splatfield lod decimate {src.name} out.ply {n} --finetune {FINETUNE_STEPS}"}
    print(f"  {name} {f:.0%} {FINETUNED}: {row['psnr']:.2f} dB, {dt:.1f} s", file=sys.stderr, flush=True)
    return row


def remeasure_ours(res: dict, src: Path) -> dict:
    """``res`` (a saved scene) with our rows (decimation, fine-tuned, the library timing) measured again and
    the peers' and pruning rows kept: for a change to ``splatfield.lod.decimate`` alone."""
    import splatfield as sf

    rows = list(res["rows"])
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for i, r in enumerate(rows):
            if r["label"] == "splatfield lod decimate":
                out = work / "ours.ply"
                _, dt = splatfield_timed(["lod", "decimate", str(src), str(out), str(r["count"])])
                if (got := _count(out)) != r["count"]:
                    raise RuntimeError(f"lod decimate wrote {got} splats, not {r['count']}")
                rows[i] = {**r, "seconds": dt, **_compare(src, out)}
                print(f"  {res['scene']} {r['fraction']:.0%} ours: {rows[i]['psnr']:.2f} dB, {dt:.1f} s",
                      file=sys.stderr, flush=True)
            elif r["label"] == FINETUNED:
                rows[i] = measure_finetuned(res["scene"], src, work, r["count"], r["fraction"])
    library = library_seconds(sf.load(src)) if res["library_seconds_25"] is not None else None
    return {**res, "rows": rows, "library_seconds_25": library, "ours_measured_again": True}


def measure_lod(name: str, src: Path, work: Path) -> list[dict]:
    import splatfield as sf

    tree = work / "tree.lod"
    _, build_s = splatfield_timed(["lod", "build", str(src), str(tree)])
    cams = work / "cams.json"
    sf.save_cameras(sf.orbit_cameras(sf.load(src), 8, 640, 480), cams)  # compare's default views
    rows = [{"label": "build", "command": f"splatfield lod build {src.name} tree.lod", "seconds": build_s}]
    for tau in TAUS:
        out = work / f"cut_{tau:g}.ply"
        _, dt = splatfield_timed(["lod", "cut", str(tree), str(out), "--cameras", str(cams), "--tau", f"{tau:g}"])
        rows.append({"label": f"cut tau={tau:g}", "tau": tau, "count": _count(out), "seconds": dt,
                     "command": f"splatfield lod cut tree.lod cut.ply --cameras cams.json --tau {tau:g}",
                     **_compare(src, out)})
        print(f"  {name} lod cut tau={tau:g}: {rows[-1]['count']:,} splats, {rows[-1]['psnr']:.2f} dB", file=sys.stderr,
              flush=True)
    return rows


def library_seconds(scene) -> float:
    """Seconds of ``decimate(scene, 25%)`` in this process, compiled kernels warmed up on a small scene first."""
    from splatfield.example import random_splats
    from splatfield.lod import decimate

    decimate(random_splats(2000, scene.sh_degree), 500)
    t = time.perf_counter()
    decimate(scene, int(round(0.25 * len(scene))))
    return time.perf_counter() - t


def bench_scene(name: str, src: Path) -> dict:
    import splatfield as sf
    from splatfield.compress.significance import significance_cameras, significance_scores

    scene = sf.load(src)
    library = library_seconds(scene) if name == "biker" else None
    scores = {"sig": significance_scores(scene, significance_cameras(scene))}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        rows = [r for f in FRACTIONS for r in measure_fraction(name, src, work, len(scene), f, scores)]
        lod = measure_lod(name, src, work)
    return {"scene": name, "file": src.name, "splats": len(scene), "sh_degree": scene.sh_degree, "rows": rows,
            "lod": lod, "library_seconds_25": library}


def validation_files(work: Path) -> dict[str, Path]:
    """Generated scenes with seeds that no design experiment used (lod_design.py runs validation_set())."""
    from validation_scenes import _untied, capture_like, tile_like

    import splatfield as sf
    from splatfield.example import example_scene

    scenes = {"val_capture_sh0": capture_like(60000, 0, seed=21), "val_capture_sh3": capture_like(30000, 3, seed=22),
              "val_example_sh3": _untied(example_scene(3, seed=23)), "val_tile": tile_like(30000, seed=24)}
    out = {}
    for name, s in scenes.items():
        out[name] = work / f"{name}.ply"
        sf.save(s, out[name])
    return out


def report(results: list[dict]) -> str:
    lines = [
        "All fidelity figures: `splatfield compare ORIGINAL OUT.ply --json` (8 orbit views at 640x480, framed on the "
        "original): mean PSNR (dB) / LPIPS. Times are wall times of the whole command on a machine shared with "
        f"other developers ({os.cpu_count()} cores; upper bounds). "
        f"`{shlex.join(['python', 'benchmarks/bench_lod.py'])}` ran every command below; the counts are the same for "
        "every method of a row.",
    ]
    for res in results:
        lines += ["", f"### {res['scene']} ({res['file']}, {res['splats']:,} splats, SH degree {res['sh_degree']})", ""]
        if res.get("ours_measured_again"):
            lines += ["Our two rows per fraction were measured again (`--resume --redo-ours`) after a change to "
                      "decimation alone; the other rows come from the earlier full run.", ""]
        lines += ["| kept | method | PSNR (dB) | SSIM | LPIPS | seconds | command |", "|---|---|---|---|---|---|---|"]
        for r in res["rows"]:
            secs = f"{r['seconds']:.1f}" if r["seconds"] is not None else ""
            lines.append(f"| {r['fraction']:.0%} ({r['count']:,}) | {r['label']} | {r['psnr']:.2f} | {r['ssim']:.4f} | "
                         f"{r['lpips']:.4f} | {secs} | `{r['command']}` |")
        lines += ["", "| level of detail | splats | PSNR (dB) | LPIPS | seconds | command |",
                  "|---|---|---|---|---|---|"]
        for r in res["lod"]:
            if "count" in r:
                lines.append(f"| {r['label']} | {r['count']:,} | {r['psnr']:.2f} | {r['lpips']:.4f} | "
                             f"{r['seconds']:.1f} | `{r['command']}` |")
            else:
                lines.append(f"| {r['label']} | {res['splats']:,} leaves | | | {r['seconds']:.1f} | `{r['command']}` |")
    lines += ["", "### Bars", ""] + bars(results)
    return "\n".join(lines) + "\n"


def _verdict(psnr: float, st: float, pruning: float) -> str:
    """The decimation bar: at least 1 dB over splat-transform -d and above the better pruning."""
    return "met" if psnr >= st + 1.0 and psnr > pruning else "MISSED"


def bars(results: list[dict]) -> list[str]:
    out = ["| scene | kept | ours (dB) | splat-transform -d (dB) | margin | --decimate-adaptive (dB) | "
           "best pruning (dB) | over pruning | bar | ours fine-tuned (dB) | bar fine-tuned |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for res in results:
        by = {}
        for r in res["rows"]:
            by.setdefault(r["fraction"], {})[r["label"]] = r
        for f, row in by.items():
            ours = row["splatfield lod decimate"]["psnr"]
            st = row["splat-transform -d"]["psnr"]
            pruning = max(row["opacity pruning"]["psnr"], row["significance pruning"]["psnr"])
            tuned = row[FINETUNED]["psnr"] if FINETUNED in row else None
            out.append(f"| {res['scene']} | {f:.0%} | {ours:.2f} | {st:.2f} | {ours - st:+.2f} | "
                       f"{row['splat-transform --decimate-adaptive']['psnr']:.2f} | {pruning:.2f} | "
                       f"{ours - pruning:+.2f} | {_verdict(ours, st, pruning)} | "
                       + (f"{tuned:.2f} | {_verdict(tuned, st, pruning)} |" if tuned is not None
                          else "not measured | |"))
    biker = next((r for r in results if r["scene"] == "biker"), None)
    if biker is not None:
        ours = next(r for r in biker["rows"] if r["fraction"] == 0.25 and r["label"] == "splatfield lod decimate")
        st = next(r for r in biker["rows"] if r["fraction"] == 0.25 and r["label"] == "splat-transform -d")
        lib = biker["library_seconds_25"]
        out += ["", f"Speed: biker to 25% ({ours['count']:,} splats) without fine-tuning took {ours['seconds']:.1f} s "
                f"as the command (`{ours['command']}`, Python start-up and file I/O included; bar <= 30 s: "
                f"{'met' if ours['seconds'] <= 30 else 'MISSED'}) and {lib:.1f} s as the library call "
                f"`splatfield.lod.decimate(biker, {ours['count']})` in a warm process; splat-transform -d took "
                f"{st['seconds']:.1f} s (`{st['command']}`)."]
    return out


def write_doc(text: str, begin: str = BEGIN, end: str = END) -> None:
    """Replace what stands between the ``begin`` and ``end`` markers of docs/LOD.md by ``text``."""
    doc = DOC.read_text()
    if begin not in doc or end not in doc:
        raise RuntimeError(f"{DOC} lacks the {begin} / {end} markers")
    head, rest = doc.split(begin, 1)
    _, tail = rest.split(end, 1)
    tmp = DOC.with_suffix(".md.tmp")
    tmp.write_text(f"{head}{begin}\n{text}{end}{tail}")
    tmp.replace(DOC)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--scenes", nargs="*", default=[*SHARED, "validation"])
    p.add_argument("--resume", action="store_true", help="keep the scenes already in results.json")
    p.add_argument("--report-only", action="store_true", help="write the report of results.json, measure nothing")
    p.add_argument("--redo-ours", action="store_true",
                   help="with --resume: measure our rows of the saved scenes again, keep the peers' rows")
    args = p.parse_args()
    saved = OUT / "results.json"
    if args.report_only:
        text = report(json.loads(saved.read_text()))
        write_doc(text)
        print(text)
        return
    if not ST.exists():
        print(f"skipped: {ST} not found (npm install)")
        return

    def measure(name: str, path: Path, previous: dict | None) -> dict:
        if previous is None:
            return bench_scene(name, path)
        return remeasure_ours(previous, path) if args.redo_ours else previous

    with tempfile.TemporaryDirectory() as keep:
        files = {k: DATA / v for k, v in SHARED.items() if k in args.scenes and (DATA / v).exists()}
        if "validation" in args.scenes:
            files |= validation_files(Path(keep))
        results = measure_scenes(files, saved, args.resume, measure)
    text = report(results)
    write_doc(text)
    print(text)


if __name__ == "__main__":
    main()
