"""The viewer's two bars on this machine: start-up time for biker and reference-mode streaming at 640x480.

Usage: python benchmarks/bench_viewer.py [--seconds S] [--screenshots DIR]   (default DIR: docs/viewer)

- start-up: ``splatfield view biker.compressed.ply --port 0`` run as a user runs it, timed from the process
  start to the line with the address (Python start, imports, loading, the server up), then to the first
  browser frame that shows the scene (headless Debian chromium, software WebGL: includes sending the splats and
  the page sorting and drawing them).
- streaming: the page at 640x480 in reference mode while the mouse drags the view round (playwright's mouse,
  30 moves a second); frames our renderer drew and sent per second, over ``--seconds``.

It also writes the screenshots of docs/VIEWER.md (browser and reference mode, depth, two
scenes side by side and their difference, labels).
"""

from __future__ import annotations

import argparse
import io
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import splatfield as sf

HERE = Path(__file__).resolve().parent
FLAGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox"]
HIDE = ".mantine-Notifications-root { display: none !important; }"


def data_dir() -> Path:
    return Path(os.environ.get("SPLATFIELD_DATA", HERE.parent.parent / "shared" / "data"))


def grab(page) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB"))


def startup(browser, biker: Path) -> tuple[float, float]:
    """(seconds to the printed address, seconds to the first drawn frame) of the CLI on biker."""
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "splatfield", "view", str(biker), "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        url = None
        while url is None:
            line = proc.stdout.readline()
            if not line and proc.poll() is not None:
                raise RuntimeError("splatfield view exited before printing its address")
            found = re.search(r"viewer running at (\S+)", line)
            url = found.group(1) if found else None
        t_url = time.perf_counter() - t0
        page = browser.new_page(viewport={"width": 640, "height": 480})
        page.goto(url)
        page.add_style_tag(content=HIDE + " .mantine-Paper-root { display: none !important; }")
        while (np.abs(grab(page).astype(int))[:-100].max(-1) > 30).mean() < 0.02:  # the default background is black
            time.sleep(0.1)
        t_frame = time.perf_counter() - t0
        page.close()
        return t_url, t_frame
    finally:
        proc.terminate()
        proc.wait(10)


def streaming(browser, biker: Path, seconds: float) -> tuple[float, int]:
    """Reference frames per second at 640x480 while the user drags the view round (mouse moves of 4 px at 30 Hz,
    back and forth); (rate, frames)."""
    from splatfield.viewer import view

    viewer = view([str(biker)], port=0, mode="reference")
    page = browser.new_page(viewport={"width": 640, "height": 480})
    try:
        page.goto(viewer.url)
        while not viewer.frames_sent:
            time.sleep(0.1)
        page.mouse.move(200, 240)
        page.mouse.down()
        start, frames0, i = time.perf_counter(), viewer.frames_sent, 0
        while time.perf_counter() - start < seconds:
            page.mouse.move(200 + 4 * (i % 60 if (i // 60) % 2 == 0 else 60 - i % 60), 240)
            i += 1
            time.sleep(1 / 30)
        page.mouse.up()
        frames = viewer.frames_sent - frames0
        return frames / (time.perf_counter() - start), frames
    finally:
        page.close()
        viewer.stop()


def screenshots(browser, out: Path) -> list[str]:
    """The screenshots of docs/VIEWER.md; returns their file names."""
    from PIL import Image

    from splatfield.lod import decimate
    from splatfield.segment import cluster
    from splatfield.viewer import ViewedScene, Viewer

    out.mkdir(parents=True, exist_ok=True)
    scenes = data_dir() / "scenes"
    biker = ViewedScene(sf.load(scenes / "biker.compressed.ply"), "biker.compressed.ply", format="compressed_ply")
    fruit = sf.load(scenes / "fruit_drops_sh3.ply")
    fruit_scene = ViewedScene(fruit, "fruit_drops_sh3.ply", format="ply")
    decimated = ViewedScene(decimate(fruit, len(fruit) // 4), "fruit_drops, decimated to 25%")
    names = []

    def shoot(viewer, name: str, settle: float, **settings) -> None:
        page = browser.new_page(viewport={"width": 960, "height": 600})
        page.goto(viewer.url)
        page.add_style_tag(content=HIDE)
        while not viewer.server.get_clients():
            time.sleep(0.1)
        for handle, value in settings.items():
            getattr(viewer, handle).value = value
        time.sleep(settle)
        Image.fromarray(grab(page)).save(out / name)
        names.append(name)
        page.close()

    v = Viewer([biker], port=0)
    shoot(v, "viewer_biker_browser.png", 25)
    shoot(v, "viewer_biker_reference_depth.png", 6, _mode="reference", _channel="depth")
    v.stop()
    v = Viewer([fruit_scene, decimated], port=0)
    shoot(v, "viewer_fruit_side_by_side.png", 8, _show="side by side")
    shoot(v, "viewer_fruit_difference.png", 8, _show="difference")
    v.stop()
    labels = cluster(fruit, 6, ("position", "colour")).int()  # six k-means clusters, as labels to show
    v = Viewer([ViewedScene(fruit.with_extras(label=labels), "fruit_drops_sh3.ply, k-means labels")], port=0)
    shoot(v, "viewer_fruit_labels.png", 8)
    v.stop()
    return names


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--screenshots", type=Path, default=HERE.parent / "docs" / "viewer")
    args = p.parse_args()
    from playwright.sync_api import sync_playwright

    biker = data_dir() / "scenes" / "biker.compressed.ply"
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path="/usr/bin/chromium", args=FLAGS)
        t_url, t_frame = startup(browser, biker)
        rate, frames = streaming(browser, biker, args.seconds)
        shots = screenshots(browser, args.screenshots)
        browser.close()
    print("| measurement | result | bar |")
    print("|---|---|---|")
    print(f"| `splatfield view biker.compressed.ply`: process start to the printed address | {t_url:.2f} s | < 5 s |")
    print(f"| ... to the first frame drawn in headless chromium (software WebGL) | {t_frame:.1f} s | - |")
    print(f"| reference mode, biker at 640x480, the view dragged round for {args.seconds:g} s | "
          f"{rate:.1f} frames/s ({frames} frames) | >= 4 frames/s |")
    print(f"\nScreenshots (960x600, headless chromium) in {args.screenshots.name}/: {', '.join(shots)}")


if __name__ == "__main__":
    main()
