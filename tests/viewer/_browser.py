"""Headless Chromium for the viewer tests: Debian's chromium driven by playwright, software WebGL."""

from __future__ import annotations

import io
import shutil
import socket
import time
from collections.abc import Callable

import numpy as np
import pytest

CHROMIUM_FLAGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox"]
# the panel and the notifications float over the canvas; hidden, the screenshot is the 3D view alone
HIDE_OVERLAYS = ".mantine-Notifications-root, .mantine-Paper-root { display: none !important; }"
GIZMO = 100  # the axes gizmo's square in the bottom-left corner, left out of every comparison


def chromium_path() -> str:
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None:
        pytest.skip("Debian's chromium is not installed (.ci/run installs it: apt-get install chromium)")
    return path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def screenshot(page) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB")).astype(np.float64)


def masked(image: np.ndarray) -> np.ndarray:
    out = image.copy()
    out[-GIZMO:, :GIZMO] = 0
    return out


def coverage(image: np.ndarray, background: float = 255.0) -> np.ndarray:
    """Pixels that differ from the background by more than 30 of 255 in some channel."""
    return masked(np.abs(image - background)).max(-1) > 30


def agreement(a: np.ndarray, b: np.ndarray, background: float = 255.0) -> tuple[float, float]:
    """(intersection over union of the covered pixels, PSNR in dB) of two uint8-valued images."""
    ca, cb = coverage(a, background), coverage(b, background)
    iou = float((ca & cb).sum() / max((ca | cb).sum(), 1))
    mse = float(((masked(a) - masked(b)) ** 2).mean()) / 255.0**2
    return iou, -10 * np.log10(max(mse, 1e-12))


def wait_until(check: Callable[[], bool], timeout: float, interval: float = 0.5) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if check():
            return True
        time.sleep(interval)
    return check()
