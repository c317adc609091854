"""A browser viewer on viser: scenes as WebGL splats or as our renderer's exact frames, two scenes compared,
labels and a selection box. A leaf: nothing in the core imports it."""

from .app import MODES, ViewedScene, Viewer, view
from .cameras import camera_from_pose, pose_of
from .export import export_html
from .frames import CHANNELS, LAYOUTS, compose, half_camera, reference_frame
from .nodes import NodeArrays, label_colours, needs_recolour, node_arrays, scene_unit, view_colours

__all__ = [
    "CHANNELS", "LAYOUTS", "MODES", "NodeArrays", "ViewedScene", "Viewer", "camera_from_pose", "compose", "export_html",
    "half_camera", "label_colours", "needs_recolour", "node_arrays", "pose_of", "reference_frame", "scene_unit",
    "view", "view_colours",
]
