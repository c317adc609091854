"""Scene editing: selections (boolean masks that combine with ``&``, ``|``, ``~``) and operations
``Splats -> Splats``, composable in order like splat-transform's actions (``apply_actions``).

Selections: ``in_box``, ``in_oriented_box``, ``in_sphere``, ``in_half_space`` (regions), ``in_range`` /
``attribute`` / ``has_label`` (attributes and labels), ``select`` (expressions such as ``"opacity > 0.05"``),
``in_rectangle``, ``in_polygon``, ``in_image_mask`` (drawn on a camera's image). Operations: ``keep``,
``delete``, ``crop_box``, ``crop_sphere``, ``filter_nan``, ``filter_sh``, ``translate``, ``rotate``, ``scale``,
``similarity_transform``, ``merge``, ``morton_reorder``, ``remove_floaters``; SH rotation ``rotate_sh``;
frames and Euler angles in :mod:`splatfield.edit.frames`. Also recolouring by label and side-by-side layout,
and collision / contact between scenes or selections (``collide``).
"""

from .actions import ACTIONS, ActionResult, ActionSpec, apply_actions
from .attributes import attribute, attribute_names, has_label, in_range
from .collide import Collision, collide
from .compose import side_by_side
from .expression import Expression, parse_expression, select
from .filters import crop_box, crop_sphere, delete, filter_nan, filter_sh, finite_mask, keep
from .floaters import FloaterReport, floater_mask, floater_tests, remove_floaters
from .frames import euler_to_rotmat, from_playcanvas_frame, rotation_in_ply_frame, to_playcanvas_frame
from .merge import merge
from .order import morton_reorder
from .projected import in_image_mask, in_polygon, in_rectangle
from .recolour import colour_by_label
from .regions import in_box, in_half_space, in_oriented_box, in_sphere
from .sh_rotation import rotate_sh, wigner_d_matrices
from .transform import rotate, scale, similarity_transform, translate

__all__ = [
    "ACTIONS", "ActionResult", "ActionSpec", "Expression", "FloaterReport", "apply_actions", "attribute",
    "attribute_names", "colour_by_label", "crop_box", "crop_sphere", "delete", "euler_to_rotmat", "filter_nan",
    "filter_sh", "finite_mask", "floater_mask", "floater_tests", "from_playcanvas_frame", "has_label",
    "in_box", "in_half_space", "in_image_mask", "in_oriented_box", "in_polygon", "in_range", "in_rectangle",
    "in_sphere", "keep", "merge", "morton_reorder", "parse_expression", "remove_floaters", "rotate",
    "rotate_sh", "rotation_in_ply_frame", "scale", "select", "side_by_side", "similarity_transform",
    "to_playcanvas_frame", "translate", "wigner_d_matrices",
    "Collision", "collide",
]
