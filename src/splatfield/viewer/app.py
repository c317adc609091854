"""The live viewer: one or two scenes in a browser, on viser.

``Viewer(scenes)`` starts a viser server that shows each scene as a Gaussian-splat node (WebGL in the browser),
with a panel of what the scene is, its orbit and given cameras as viewpoints, and two ways to draw:

- browser: viser's splat node; view-dependent colour is the scene's SH evaluated for the camera's position and
  sent again when the camera has turned far enough (:func:`~splatfield.viewer.nodes.needs_recolour`);
- reference: our renderer draws the client's exact view on the server (SH, optional antialiasing, colour,
  depth or alpha) and streams it as the page's background; with two scenes also side by side, by a swipe line
  or as their difference.

Overlays: per-splat labels (``extras["label"]``: colour by label, hide one), a selection box whose content
exports as a ``splatfield edit`` command line, a level-of-detail tree's cut at a tau slider, and with two scenes
``collide``'s hulls and contacts.
"""

from __future__ import annotations

import contextlib
import io
import shlex
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..camera import Camera
from ..orbit import orbit_cameras, robust_bounds
from ..splats import Splats
from .cameras import camera_from_pose, pose_of
from .frames import CHANNELS, compose, reference_frame
from .nodes import label_colours, needs_recolour, node_arrays, scene_unit, view_colours

MODES = ("browser", "reference")
SHOW_BROWSER = ("A", "B", "A + B")  # what browser mode can show of two scenes
SHOW_REFERENCE = ("side by side", "swipe", "difference")  # layouts that exist only as reference frames
CONTACT_COLOUR = (1.0, 0.0, 0.0)
DEFAULT_TAU = 4.0  # pixels: a level-of-detail tree is cut to nodes that look no larger than this
ORBIT_VIEWS = 8
JPEG_QUALITY = 90
RECOLOUR_INTERVAL_S = 0.3  # at most this often are colours sent again while the camera moves


@dataclass
class ViewedScene:
    """A scene to show, with what the panel says about it."""

    splats: Splats
    name: str = "scene"
    path: str | None = None  # the file it came from (the exported edit command names it)
    format: str | None = None
    tree: Any = None  # a level-of-detail tree (lod.open_tree): ``splats`` is then its cut for the camera

    def summary(self) -> str:
        """Markdown lines: name, format, count, SH degree, bounds."""
        s = self.splats
        lines = [f"**{self.name}**", f"format: {self.format or 'in memory'}", f"splats: {len(s):,}",
                 f"SH degree: {s.sh_degree}"]
        if len(s):
            lo, hi = s.means.detach().amin(0).tolist(), s.means.detach().amax(0).tolist()
            lines.append("bounds: (" + ", ".join(f"{v:.3g}" for v in lo) + ") .. ("
                         + ", ".join(f"{v:.3g}" for v in hi) + ")")
        if "label" in s.extras:
            lines.append(f"labels: {len(torch.unique(s.extras['label']))}")
        if self.tree is not None:
            lines.append(f"level-of-detail tree: {self.tree.num_leaves:,} leaves, {self.tree.num_nodes:,} nodes")
        return "  \n".join(lines)


@dataclass
class _ClientState:
    """Per browser tab: the camera it last reported and the reference frames it was sent."""

    camera: Camera | None = None
    frames_sent: int = 0
    event: threading.Event = field(default_factory=threading.Event)


class Viewer:
    """A running viewer of one or two scenes; :meth:`stop` ends it.

    Args:
        scenes: one or two scenes (the second is compared with the first).
        cameras: extra viewpoints (e.g. a capture's cameras), beside ``ORBIT_VIEWS`` auto-framed orbit views.
        host, port: where the server listens (localhost by default: nothing outside the machine reaches it).
        mode: "browser" or "reference" at start.
        background: (3,) colour in [0, 1] behind the splats in both modes (the panel changes it).
    """

    def __init__(self, scenes: Sequence[ViewedScene], cameras: Sequence[Camera] = (), host: str = "127.0.0.1",
                 port: int = 8080, mode: str = "browser",
                 background: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        import viser

        if not 1 <= len(scenes) <= 2:
            raise ValueError(f"the viewer shows one or two scenes, got {len(scenes)}")
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; choose one of {', '.join(MODES)}")
        self.scenes = list(scenes)
        first = self.scenes[0].splats
        self.viewpoints = orbit_cameras(first, ORBIT_VIEWS) + list(cameras)
        lo, hi = robust_bounds(first.means.detach()) if len(first) else (np.zeros(3) - 1, np.zeros(3) + 1)
        self.centre, self.radius = (lo + hi) / 2, max(float(np.linalg.norm(hi - lo)) / 2, 1e-6)
        self._lock = threading.Lock()
        self._clients: dict[int, _ClientState] = {}
        self._stopping = threading.Event()
        self._eye_sent: np.ndarray | None = None
        self._last_recolour = 0.0
        with contextlib.redirect_stdout(io.StringIO()):  # viser prints a banner even when not verbose
            self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.server.scene.set_up_direction("-y")  # graphdeco's frame: y down
        self._hidden_labels: set[int] = set()
        self._contacts: tuple[np.ndarray, np.ndarray] | None = None  # splats collide() found touching, per scene
        self._tau = None  # the level-of-detail slider, when a scene is a tree
        self._build_scene()
        self._build_gui(mode, background)
        self._set_initial_camera(self.viewpoints[0])
        self._plain_background(self.server)  # in the scene's state: new clients and exported pages get it
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(lambda c: self._clients.pop(c.client_id, None))
        self._worker = threading.Thread(target=self._reference_loop, daemon=True)
        self._worker.start()

    # ------------------------------------------------------------------ public
    @property
    def url(self) -> str:
        host = self.server.get_host()
        return f"http://{'127.0.0.1' if host in ('0.0.0.0', '') else host}:{self.server.get_port()}"

    @property
    def frames_sent(self) -> int:
        """Reference frames streamed so far, over all clients."""
        return sum(c.frames_sent for c in self._clients.values())

    def go_to(self, camera: Camera) -> None:
        """Move every connected client's camera to ``camera`` (its pose and vertical field of view; each client
        keeps its canvas size)."""
        pose = pose_of(camera, float(np.linalg.norm(camera.center - self.centre)) or self.radius)
        for client in self.server.get_clients().values():
            with client.atomic():
                client.camera.fov = pose["fov"]
                client.camera.position = pose["position"]
                client.camera.look_at = pose["look_at"]
                client.camera.up_direction = pose["up_direction"]
            self._camera_moved(client.client_id, client.camera)  # the page does not echo a move it was sent

    def stop(self) -> None:
        self._stopping.set()
        for c in list(self._clients.values()):
            c.event.set()
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()

    # ------------------------------------------------------------------ scene nodes
    def _build_scene(self) -> None:
        self._nodes: dict[int, Any] = {}  # scene index -> its splat node; only shown scenes have one
        self._unit = scene_unit(self.scenes[0].splats)  # one unit for both scenes: "A + B" shows them together
        self._eye_sent = self.viewpoints[0].center
        self._frustums_shown = []
        for i, cam in enumerate(self.viewpoints):
            frustum = self.server.scene.add_camera_frustum(
                f"/viewpoints/{i:03d}", fov=2 * np.arctan(cam.height / (2 * cam.fy)), aspect=cam.width / cam.height,
                scale=0.08 * self.radius, color=(90, 160, 255) if i >= ORBIT_VIEWS else (120, 120, 120),
                wxyz=_wxyz(cam.camera_to_world[:3, :3]), position=cam.center, visible=False)
            frustum.on_click(lambda _, cam=cam: self.go_to(cam))
            self._frustums_shown.append(frustum)

    def _colours(self, index: int, eye: np.ndarray | None) -> np.ndarray:
        s = self.scenes[index].splats
        if self._by_label is not None and self._by_label.value and "label" in s.extras:
            rgb = label_colours(s.extras["label"].cpu().numpy())
        else:
            rgb = view_colours(s, eye)
        if self._contacts is not None:
            rgb[self._contacts[index]] = CONTACT_COLOUR
        return rgb

    def _opacities(self, index: int) -> np.ndarray:
        s = self.scenes[index].splats
        op = s.opacities.detach().cpu().float().numpy()[:, None].copy()
        if self._hidden_labels and "label" in s.extras:
            op[np.isin(s.extras["label"].cpu().numpy(), sorted(self._hidden_labels))] = 0
        return op

    def _show_nodes(self, indices: Sequence[int]) -> None:
        """Only the scenes ``indices`` as splat nodes in the browser. Nodes are removed rather than hidden: with
        software WebGL a hidden node of biker's size still slowed every frame of the page ~40x."""
        with self._lock:
            for i in [i for i in self._nodes if i not in indices]:
                self._nodes.pop(i).remove()
            for index in indices:
                if index not in self._nodes:
                    self._add_node(index)

    def _add_node(self, index: int) -> None:
        arr = node_arrays(self.scenes[index].splats, self._eye_sent, unit=self._unit)
        self._nodes[index] = self.server.scene.add_gaussian_splats(
            f"/scene_{'ab'[index]}", centers=arr.centers, covariances=arr.covariances,
            rgbs=self._colours(index, self._eye_sent), opacities=self._opacities(index), scale=arr.unit)

    def _refresh_nodes(self, eye: np.ndarray | None) -> None:
        with self._lock:
            for i, handle in self._nodes.items():
                handle.rgbs = self._colours(i, eye)
                handle.opacities = self._opacities(i)
            self._eye_sent = eye
            self._last_recolour = time.monotonic()

    # ------------------------------------------------------------------ GUI
    def _build_gui(self, mode: str, background: tuple[float, float, float]) -> None:
        gui = self.server.gui
        with gui.add_folder("Scene"):
            self._info = [gui.add_markdown(s.summary()) for s in self.scenes]
        with gui.add_folder("Viewpoints"):
            names = [c.name or f"view {i}" for i, c in enumerate(self.viewpoints)]
            self._viewpoint = gui.add_dropdown("go to", names, initial_value=names[0])
            self._viewpoint.on_update(lambda _: self.go_to(self.viewpoints[names.index(self._viewpoint.value)]))
            self._frustums = gui.add_checkbox("show cameras", False)
            self._frustums.on_update(lambda _: self._show_frustums(self._frustums.value))
        with gui.add_folder("Rendering"):
            self._mode = gui.add_dropdown("mode", MODES, initial_value=mode,
                                          hint="browser: WebGL splats, SH for the camera; reference: our renderer")
            self._channel = gui.add_dropdown("reference shows", CHANNELS, initial_value="rgb")
            self._antialiased = gui.add_checkbox("antialiased (reference)", False)
            self._background = gui.add_rgb("background", tuple(int(round(255 * c)) for c in background))
            self._fps = gui.add_markdown("")
        for handle in (self._mode, self._channel, self._antialiased, self._background):
            handle.on_update(lambda _: self._mode_changed())
        self._show = self._split = None
        if len(self.scenes) == 2:
            with gui.add_folder("Compare"):
                self._show = gui.add_dropdown("show", SHOW_BROWSER + SHOW_REFERENCE, initial_value="A",
                                              hint="side by side, swipe and difference draw in reference mode")
                self._split = gui.add_slider("swipe at", 0.0, 1.0, 0.01, 0.5)
                swap = gui.add_button("toggle A / B")
            swap.on_click(lambda _: self._toggle())
            for handle in (self._show, self._split):
                handle.on_update(lambda _: self._mode_changed())
        self._by_label = None
        labels = sorted({int(v) for s in self.scenes if "label" in s.splats.extras
                         for v in torch.unique(s.splats.extras["label"]).tolist()})
        if labels:
            with gui.add_folder("Labels"):
                self._by_label = gui.add_checkbox("colour by label", True)
                pick = gui.add_dropdown("label", [str(v) for v in labels], initial_value=str(labels[0]))
                shown = gui.add_checkbox("label shown", True)
            self._by_label.on_update(lambda _: self._refresh_nodes(self._eye_sent))
            pick.on_update(lambda _: setattr(shown, "value", int(pick.value) not in self._hidden_labels))

            def toggle_label(_) -> None:
                (self._hidden_labels.discard if shown.value else self._hidden_labels.add)(int(pick.value))
                self._refresh_nodes(self._eye_sent)
            shown.on_update(toggle_label)
            self._refresh_nodes(self._eye_sent)
        self._build_selection()
        self._build_lod()
        self._build_collision()
        self._mode_changed()  # node visibility for the starting mode

    def _build_selection(self) -> None:
        gui = self.server.gui
        with gui.add_folder("Selection", expand_by_default=False):
            enabled = gui.add_checkbox("selection box", False)
            size = gui.add_vector3("box size", tuple([self.radius] * 3), min=(0.0, 0.0, 0.0), step=0.01)
            count = gui.add_markdown("")
            command = gui.add_text("edit command", "", disabled=False)
        controls = self.server.scene.add_transform_controls("/selection", scale=0.5 * self.radius,
                                                            disable_rotations=True, position=self.centre,
                                                            visible=False)
        box = self.server.scene.add_box("/selection/box", color=(255, 200, 0), dimensions=size.value,
                                        wireframe=True, visible=False)

        def update(_=None) -> None:
            controls.visible = box.visible = enabled.value
            box.dimensions = size.value
            lo, hi = self.selection_box(np.asarray(controls.position), np.asarray(size.value))
            inside = int(self.in_box(lo, hi).sum())
            count.content = f"{inside:,} of {len(self.scenes[0].splats):,} splats inside"
            corners = ",".join(f"{v:.6g}" for v in (*lo, *hi))
            src = self.scenes[0].path or "SCENE"
            stem = src.rsplit(".", 1)[0] if src != "SCENE" else "scene"
            command.value = shlex.join(["splatfield", "edit", src, f"{stem}.crop.ply", "--crop-box", corners])
        for handle in (enabled, size):
            handle.on_update(update)
        controls.on_update(update)
        self._selection = (enabled, controls, size)
        self._edit_command = command
        update()

    @property
    def edit_command(self) -> str:
        """The ``splatfield edit`` command line that crops the first scene to the selection box."""
        return self._edit_command.value

    def _build_lod(self) -> None:
        """A tau slider for scenes that are level-of-detail trees: each is shown as its cut for the camera."""
        if not any(s.tree is not None for s in self.scenes):
            return
        gui = self.server.gui
        with gui.add_folder("Level of detail"):
            self._tau = gui.add_slider("tau (pixels)", 0.0, 64.0, 0.5, DEFAULT_TAU,
                                       hint="the coarsest nodes that look no larger than this; 0: the leaves")
            self._lod_info = gui.add_markdown("")
        self._tau.on_update(lambda _: self.recut())
        self._cut_camera = self.viewpoints[0]
        self.recut()

    def recut(self, camera: Camera | None = None) -> None:
        """Cut every tree scene again at the slider's tau for ``camera`` (default: the last one cut for)."""
        from ..lod import cut

        if self._tau is None:
            return
        self._cut_camera = camera or self._cut_camera
        lines = []
        for i, scene in enumerate(self.scenes):
            if scene.tree is None:
                continue
            scene.splats = cut(scene.tree, [self._cut_camera], float(self._tau.value))
            lines.append(f"{scene.name}: {len(scene.splats):,} nodes (the tree has {scene.tree.num_leaves:,} leaves)")
            with self._lock:
                if i in self._nodes:
                    self._nodes.pop(i).remove()
                    self._add_node(i)
        self._lod_info.content = "  \n".join(lines)
        for info, scene in zip(self._info, self.scenes, strict=True):
            info.content = scene.summary()
        for c in self._clients.values():
            c.event.set()

    def _build_collision(self) -> None:
        """With two scenes: ``collide``'s verdict, its hulls and the contacting splats, on request."""
        if len(self.scenes) != 2:
            return
        gui = self.server.gui
        with gui.add_folder("Collision", expand_by_default=False):
            run = gui.add_button("test collision", hint="splatfield collide A B: hulls, margin, contacts")
            self._collision_info = gui.add_markdown("")
        run.on_click(lambda _: self.collide())

    def collide(self):
        """Run :func:`~splatfield.edit.collide.collide` on the two scenes and show its hulls (A blue, B orange),
        the box around the contacts (red) and the contacting splats (red); returns the :class:`Collision`."""
        from scipy.spatial import ConvexHull

        from ..edit.collide import collide

        a, b = (s.splats for s in self.scenes)
        result = collide(a, b)
        for name, vertices, colour in (("a", result.hull_a, (60, 120, 255)), ("b", result.hull_b, (255, 140, 40))):
            if len(vertices) >= 4:
                faces = ConvexHull(vertices).simplices
                self.server.scene.add_mesh_simple(f"/collision/hull_{name}", vertices.astype(np.float32),
                                                  faces.astype(np.uint32), color=colour, opacity=0.25)
        if result.contact_box is not None:
            lo, hi = result.contact_box
            self.server.scene.add_box("/collision/contacts", color=(255, 0, 0), dimensions=np.maximum(hi - lo, 1e-6),
                                      wireframe=True, position=(lo + hi) / 2)
        self._contacts = (result.contact_mask_a.cpu().numpy(), result.contact_mask_b.cpu().numpy())
        self._collision_info.content = (f"{result.verdict}: margin {result.margin:.4g} "
                                        f"(bound {result.margin_bound:.4g}), {result.contacts:,} contacting pairs")
        self._refresh_nodes(self._eye_sent)
        return result

    @staticmethod
    def selection_box(position: np.ndarray, size: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(min, max) corners of the axis-aligned box of ``size`` centred on ``position``."""
        return position - size / 2, position + size / 2

    def in_box(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Mask of the first scene's splats whose centre lies in the box (the rule of ``edit --crop-box``)."""
        from ..edit.regions import in_box

        return in_box(self.scenes[0].splats, lo, hi).cpu().numpy()

    def _show_frustums(self, visible: bool) -> None:
        for handle in self._frustums_shown:
            handle.visible = visible

    def _toggle(self) -> None:
        assert self._show is not None
        self._show.value = "B" if self._show.value == "A" else "A"

    def _mode_changed(self) -> None:
        reference = self._mode.value == "reference"
        show = self._show.value if self._show is not None else "A"
        if show in SHOW_REFERENCE and not reference:
            self._mode.value = "reference"  # these layouts exist only as reference frames
            return
        self._show_nodes(() if reference else (0, 1) if show == "A + B" else ("AB".index(show),))
        if not reference:
            self._plain_background(self.server)  # for clients yet to connect
            for client in self.server.get_clients().values():
                self._plain_background(client)
        for c in self._clients.values():
            c.event.set()

    @property
    def background(self) -> tuple[float, float, float]:
        return tuple(c / 255 for c in self._background.value)  # type: ignore[return-value]

    def _plain_background(self, target) -> None:
        """Browser mode: behind the splats, the background colour (a one-pixel image, stretched), for one client
        or (``target`` the server) for all."""
        target.scene.set_background_image(np.array(self._background.value, np.uint8).reshape(1, 1, 3), format="png")

    def _set_initial_camera(self, camera: Camera) -> None:
        pose = pose_of(camera, float(np.linalg.norm(camera.center - self.centre)))
        init = self.server.initial_camera
        init.position, init.look_at, init.up = pose["position"], pose["look_at"], pose["up_direction"]
        init.fov = pose["fov"]

    # ------------------------------------------------------------------ clients and streaming
    def _on_connect(self, client) -> None:
        state = _ClientState()
        self._clients[client.client_id] = state

        client.camera.on_update(lambda cam: self._camera_moved(client.client_id, cam))

    def _camera_moved(self, client_id: int, cam) -> None:
        """A client's camera changed (it reported a move, or :meth:`go_to` moved it): a new reference frame, or
        colours for the new eye once it has moved far enough."""
        state = self._clients.get(client_id)
        if state is None:
            return
        state.camera = camera_from_pose(cam.position, cam.wxyz, cam.fov, max(cam.image_width, 1),
                                        max(cam.image_height, 1))
        if self._tau is not None and needs_recolour(self._cut_camera.center, cam.position, self.centre):
            self.recut(state.camera)
        if self._mode.value == "reference":
            state.event.set()
        elif needs_recolour(self._eye_sent, cam.position, self.centre) and \
                time.monotonic() - self._last_recolour > RECOLOUR_INTERVAL_S:
            self._refresh_nodes(np.asarray(cam.position))

    def reference_image(self, camera: Camera) -> np.ndarray:
        """The frame reference mode sends for ``camera`` with the panel's current settings."""
        kw = {"channel": self._channel.value, "antialiased": self._antialiased.value, "background": self.background}
        show = self._show.value if self._show is not None else "A"
        if show in ("A", "B"):
            return reference_frame(self.scenes["AB".index(show)].splats, camera, **kw)
        if show == "A + B":
            degree = max(s.splats.sh_degree for s in self.scenes)
            both = Splats.concat([s.splats.without_extras().with_sh_degree(degree) for s in self.scenes])
            return reference_frame(both, camera, **kw)
        return compose(self.scenes[0].splats, self.scenes[1].splats, camera, show,
                       split=self._split.value if self._split is not None else 0.5, **kw)

    def _reference_loop(self) -> None:
        started, frames = time.monotonic(), 0
        while not self._stopping.is_set():
            pending = [(cid, c) for cid, c in list(self._clients.items()) if c.event.is_set()]
            if not pending:
                time.sleep(0.005)
                continue
            for cid, state in pending:
                state.event.clear()
                client = self.server.get_clients().get(cid)
                if client is None or state.camera is None or self._mode.value != "reference":
                    continue
                try:
                    frame = self.reference_image(state.camera)
                except Exception as e:  # shown in the panel: the stream goes on with the next camera
                    self._fps.content = f"reference frame failed: {type(e).__name__}: {e}"
                    continue
                client.scene.set_background_image(frame, format="jpeg", jpeg_quality=JPEG_QUALITY)
                state.frames_sent += 1
                frames += 1
            now = time.monotonic()
            if now - started > 1.0:  # the rate while frames stream; an idle second leaves the last one shown
                if frames:
                    self._fps.content = f"reference: {frames / (now - started):.1f} frames/s"
                started, frames = now, 0


def _wxyz(rotation: np.ndarray) -> np.ndarray:
    from ..geometry import rotmat_to_quat

    return rotmat_to_quat(torch.as_tensor(rotation)[None])[0].numpy()


def view(paths: Sequence[str], cameras: str | None = None, host: str = "127.0.0.1", port: int = 8080,
         mode: str = "browser", background: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Viewer:
    """Load one or two scene files (any format ``sf.load`` reads) and a camera file, and start a :class:`Viewer`
    (the library twin of ``splatfield view``); the caller stops it."""
    from ..io import detect_format, load
    from ..io.cameras import load_cameras
    from ..lod import cut, open_tree
    from ..lod.store import INDEX

    if not 1 <= len(paths) <= 2:
        raise ValueError(f"view takes one or two scenes, got {len(paths)}")
    prefixes = ("A: ", "B: ") if len(paths) == 2 else ("",)
    scenes = []
    for prefix, p in zip(prefixes, paths, strict=True):
        if Path(p).is_dir() and (Path(p) / INDEX).is_file():  # a level-of-detail tree: shown as its cut
            tree = open_tree(p)
            corners = np.asarray(tree.bounds[np.asarray(tree.roots)]).reshape(-1, 3)  # the roots' boxes
            first = orbit_cameras(corners, 1)[0]
            scenes.append(ViewedScene(cut(tree, [first], DEFAULT_TAU), name=prefix + str(p), path=str(p),
                                      format="level-of-detail tree", tree=tree))
        else:
            scenes.append(ViewedScene(load(p), name=prefix + str(p), path=str(p), format=detect_format(p)))
    return Viewer(scenes, load_cameras(cameras) if cameras else (), host=host, port=port, mode=mode,
                  background=background)
