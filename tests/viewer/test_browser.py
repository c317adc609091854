"""The viewer in a real browser (headless Chromium, software WebGL): it draws the scene as our renderer does from
the same camera, shows the right count, follows camera moves, and shows two scenes."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
import torch
from _browser import CHROMIUM_FLAGS, HIDE_OVERLAYS, agreement, chromium_path, free_port, screenshot, wait_until

import splatfield as sf
from splatfield.viewer import ViewedScene, Viewer, camera_from_pose, compose

pytest.importorskip("viser", reason="the viewer needs viser (pip install splatfield[viewer])")
sync_api = pytest.importorskip("playwright.sync_api", reason="browser tests need playwright (pip install playwright)")

WHITE = (1.0, 1.0, 1.0)
SIZE = {"width": 640, "height": 480}
RENDER_TIMEOUT = 120.0  # software WebGL on two cores draws biker's 152k splats in tens of seconds


@pytest.fixture(scope="module")
def browser():
    path = chromium_path()
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=path, args=CHROMIUM_FLAGS)
        yield b
        b.close()


@pytest.fixture
def open_viewer(browser):
    opened = []

    def start(scenes, **kw):
        viewer = Viewer(scenes, port=free_port(), background=WHITE, **kw)
        page = browser.new_page(viewport=SIZE)
        opened.append((viewer, page))
        page.goto(viewer.url)
        assert wait_until(lambda: len(viewer.server.get_clients()) == 1, 30), "the page never connected"
        return viewer, page

    yield start
    for viewer, page in opened:
        page.close()
        viewer.stop()


def client_camera(viewer: Viewer) -> sf.Camera:
    cam = next(iter(viewer.server.get_clients().values())).camera
    assert wait_until(lambda: cam.update_timestamp != 0, 30), "the page never reported its camera"
    return camera_from_pose(cam.position, cam.wxyz, cam.fov, cam.image_width, cam.image_height)


def renders_like(page, viewer: Viewer, expected: Callable[[sf.Camera], np.ndarray], iou: float = 0.85,
                 psnr: float = 22.0) -> bool:
    """Waits until the page (overlays hidden) shows ``expected(camera)`` for the camera the page reports (it
    may still be settling after a move); True if it did before the timeout."""
    page.add_style_tag(content=HIDE_OVERLAYS)
    seen = {}

    def check() -> bool:
        seen["agreement"] = agreement(screenshot(page), expected(client_camera(viewer)))
        return seen["agreement"][0] >= iou and seen["agreement"][1] >= psnr
    ok = wait_until(check, RENDER_TIMEOUT)
    if not ok:
        print("last agreement (IoU, PSNR):", seen.get("agreement"))
    return ok


def rendered(splats: sf.Splats) -> Callable[[sf.Camera], np.ndarray]:
    def image(camera: sf.Camera) -> np.ndarray:
        with torch.no_grad():
            return sf.render(splats, camera, background=WHITE).rgb.clamp(0, 1).numpy() * 255
    return image


def scene_from(shared_scene, name: str) -> ViewedScene:
    path = shared_scene(name)
    return ViewedScene(sf.load(path), name=name, path=str(path), format=sf.io.detect_format(path))


@pytest.mark.parametrize("name", ["biker.compressed.ply", "fruit_drops_sh3.ply"])
def test_the_page_draws_the_scene_as_the_renderer_does(open_viewer, shared_scene, name):
    scene = scene_from(shared_scene, name)
    viewer, page = open_viewer([scene])
    assert page.get_by_text(f"splats: {len(scene.splats):,}").count() == 1  # the panel's count
    assert page.get_by_text(f"SH degree: {scene.splats.sh_degree}").count() == 1
    np.testing.assert_allclose(client_camera(viewer).center, viewer.viewpoints[0].center, atol=1e-3 * viewer.radius)
    assert renders_like(page, viewer, rendered(scene.splats))


def test_moving_the_camera_moves_the_image(open_viewer, shared_scene):
    scene = scene_from(shared_scene, "fruit_drops_sh3.ply")
    viewer, page = open_viewer([scene])
    assert renders_like(page, viewer, rendered(scene.splats))
    first = screenshot(page)
    viewer.go_to(viewer.viewpoints[3])
    assert wait_until(lambda: np.linalg.norm(client_camera(viewer).center - viewer.viewpoints[3].center)
                      < 1e-3 * viewer.radius, 30), "the client camera did not move"
    assert renders_like(page, viewer, rendered(scene.splats))  # SH colours re-sent for the new eye included
    assert agreement(screenshot(page), first)[1] < 20.0  # and it is a different picture


def test_two_scenes_toggle_and_side_by_side(open_viewer, shared_scene):
    a = scene_from(shared_scene, "fruit_drops_sh3.ply")
    sh = a.splats.sh.clone()
    sh[:, 0, 2] += 1.0  # B: the same scene, bluer
    b = ViewedScene(a.splats.replace(sh=sh), name="bluer")
    viewer, page = open_viewer([a, b])
    assert renders_like(page, viewer, rendered(a.splats))
    viewer._show.value = "B"
    assert renders_like(page, viewer, rendered(b.splats))
    viewer._show.value = "side by side"  # a reference-mode layout: the mode follows
    assert viewer._mode.value == "reference"

    def both(cam: sf.Camera) -> np.ndarray:
        return compose(a.splats, b.splats, cam, "side by side", background=WHITE).astype(np.float64)
    assert renders_like(page, viewer, both, iou=0.9, psnr=28.0)
    assert viewer.frames_sent >= 1


def test_the_exported_page_draws_the_scene_without_a_server(browser, shared_scene, tmp_path):
    from splatfield.viewer import export_html

    scene = scene_from(shared_scene, "fruit_drops_sh3.ply")
    page_file = tmp_path / "fruit.html"
    export_html(scene.splats, page_file, background=WHITE)
    page = browser.new_page(viewport=SIZE)
    try:
        page.goto(page_file.as_uri())
        page.add_style_tag(content=HIDE_OVERLAYS)
        first_view = sf.orbit_cameras(scene.splats, 1, SIZE["width"], SIZE["height"])[0]
        expected = rendered(scene.splats)(first_view)
        seen = {}

        def drawn() -> bool:
            seen["agreement"] = agreement(screenshot(page), expected)
            return seen["agreement"][0] >= 0.9 and seen["agreement"][1] >= 20.0
        assert wait_until(drawn, RENDER_TIMEOUT), seen
    finally:
        page.close()
