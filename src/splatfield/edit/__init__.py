"""Scene editing: operations ``Splats -> Splats``. Today: translate / scale, recolouring by label, side-by-side
composition."""

from .compose import side_by_side
from .recolour import colour_by_label
from .transform import scale, translate

__all__ = ["colour_by_label", "scale", "side_by_side", "translate"]
