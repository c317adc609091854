"""Agreement of the two shared quantisations of one scene: `biker.spz` (SPZ v4, RUB frame) and
`biker.compressed.ply` (SuperSplat compressed PLY), rendered from the same cameras.

Bar (issue 2): mean PSNR >= 30 dB with the spec's frame conversion. The same comparison with the
SPZ positions taken as stored (the @playcanvas/splat-transform 3.7 convention) is shown beside it:
that decode is the scene turned 180 degrees about x, so it should disagree badly.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("SPLATFIELD_DATA", ROOT.parent / "shared" / "data")) / "scenes"


def run(extra: list[str]) -> dict:
    cmd = [sys.executable, "-m", "splatfield.cli", "compare", str(DATA / "biker.compressed.ply"),
           str(DATA / "biker.spz"), "--json", *extra]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    return json.loads(out)


def main() -> None:
    if not (DATA / "biker.spz").exists():
        print(f"skipped: {DATA / 'biker.spz'} not found")
        return
    print("| command | views | mean PSNR (dB) | mean SSIM | mean LPIPS |")
    print("|---|---|---|---|---|")
    for extra in ([], ["--spz-frame", "as_stored"], ["--width", "1280", "--height", "720", "--views", "4"]):
        r = run(extra)
        shown = " ".join(["splatfield compare biker.compressed.ply biker.spz", *extra])
        print(f"| `{shown}` | {len(r['views'])} | {r['psnr']:.2f} | {r['ssim']:.4f} | {r['lpips']:.4f} |")


if __name__ == "__main__":
    main()
