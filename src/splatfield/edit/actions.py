"""Ordered edit actions, splat-transform style: the library twin of ``splatfield edit``.

``apply_actions(splats, [("rotate", (30, 45, 60)), ("keep", "opacity > 0.05"), ("morton", None)])`` applies
each action in turn. :data:`ACTIONS` is the one table of actions: the command line builds its options and
help from it, so adding an action is adding one :class:`ActionSpec` entry.

Convention:
    - An action is ``(name, value)``: the name as on the command line without its dashes ("crop-box"; "_"
      works for "-"), the value either the command line's text ("1,2,3") or the Python value it stands for
      ((1, 2, 3)); flags take None.
    - ``frame`` says which frame coordinates, Euler angles and the attributes x, y, z, rot_*, f_rest_* of
      every action are in (:mod:`splatfield.edit.frames`). The default, "ply", is the scene's own frame, the
      frame of :class:`~splatfield.Splats` that every other splatfield command speaks (the bounds of
      ``splatfield info``, the cameras of ``render`` and ``compare``), so a box read off ``info`` crops that
      region. "playcanvas" is splat-transform 3.7's (the PLY scene turned 180 degrees about z), for taking a
      splat-transform command line verbatim: the same actions then do what its ``-t -r -s -B -S`` do to the
      same PLY file. In that frame the scene is turned into it before the first action and back after the
      last, both exactly.
    - Every action is checked before the first one runs, so a bad action fails before any work.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..lod.decimate import decimate, target_count
from ..splats import Splats
from .expression import Expression, parse_expression
from .filters import crop_box, crop_sphere, delete, filter_nan, filter_sh, keep
from .floaters import remove_floaters
from .frames import check_frame, euler_to_rotmat, from_playcanvas_frame, to_playcanvas_frame
from .order import morton_reorder
from .regions import in_box
from .transform import rotate, scale, translate


def _numbers(value: Any, count: int, what: str) -> tuple[float, ...]:
    """``count`` finite floats from "a,b,c" text or a sequence."""
    if isinstance(value, str):
        parts = [p.strip() for p in value.split(",")]
        try:
            numbers = [float(p) for p in parts]
        except ValueError:
            raise ValueError(f"expects {what} ({count} comma-separated numbers), got {value!r}") from None
    else:
        try:
            numbers = [float(v) for v in np.asarray(value, dtype=np.float64).reshape(-1)]
        except (TypeError, ValueError):
            raise ValueError(f"expects {what} ({count} numbers), got {value!r}") from None
    if len(numbers) != count or not all(np.isfinite(numbers)):
        raise ValueError(f"expects {what} ({count} finite numbers), got {value!r}")
    return tuple(numbers)


def _positive(value: Any) -> float:
    (factor,) = _numbers(value, 1, "a factor")
    if factor <= 0:
        raise ValueError(f"expects a factor > 0, got {value!r}")
    return factor


def _box(value: Any) -> tuple[float, ...]:
    box = _numbers(value, 6, "x,y,z,X,Y,Z")
    if any(lo > hi for lo, hi in zip(box[:3], box[3:], strict=True)):
        raise ValueError(f"expects the minimum corner x,y,z before the maximum X,Y,Z, got {value!r}")
    return box


def _sphere(value: Any) -> tuple[float, ...]:
    sphere = _numbers(value, 4, "x,y,z,radius")
    if sphere[3] < 0:
        raise ValueError(f"expects a radius >= 0, got {value!r}")
    return sphere


def _degree(value: Any) -> int:
    text = str(value).strip()
    if not text.isdigit() or not 0 <= int(text) <= 3:
        raise ValueError(f"expects an SH degree 0..3, got {value!r}")
    return int(text)


def _expression(value: Any) -> Expression:
    return value if isinstance(value, Expression) else parse_expression(value)


def _flag(value: Any) -> None:
    if value not in (None, True):
        raise ValueError(f"takes no value, got {value!r}")


def _floater_criteria(value: Any) -> dict[str, float]:
    if value in (None, True):
        return {}
    if not isinstance(value, dict):
        raise ValueError(f"takes no value on the command line, or a dict of floater_tests keywords; got {value!r}")
    return value


def _remove_floaters(splats: Splats, criteria: dict[str, float]) -> tuple[Splats, str]:
    out, report = remove_floaters(splats, **criteria)
    return out, f"faint {report.faint}, huge {report.huge}, isolated {report.isolated}"


def _decimation(value: Any) -> str:
    text = str(value).strip()
    target_count(text, 2**62)  # the syntax only: the count is checked against the scene when the action runs
    return text


def _decimate(splats: Splats, spec: str) -> tuple[Splats, str]:
    # a count above the scene's keeps it whole, as splat-transform's --decimate does
    n = target_count(spec, len(splats)) if spec.endswith("%") else min(int(spec), len(splats))
    return decimate(splats, n), ""


def _plain(fn: Callable[[Splats, Any], Splats]) -> Callable[[Splats, Any], tuple[Splats, str]]:
    return lambda s, v: (fn(s, v), "")


@dataclass(frozen=True)
class ActionSpec:
    """One edit action.

    Attributes:
        name: the command-line option without its dashes.
        metavar: the value's form in help texts; None for a flag.
        help: one line for ``--help``.
        coerce: command-line text or a Python value -> the checked value ``run`` takes (ValueError if bad).
        run: (splats, value) -> (splats, a note for the log, often "").
    """

    name: str
    metavar: str | None
    help: str
    coerce: Callable[[Any], Any]
    run: Callable[[Splats, Any], tuple[Splats, str]]


ACTIONS: dict[str, ActionSpec] = {spec.name: spec for spec in (
    ActionSpec("translate", "x,y,z", "move by (x, y, z)", lambda v: _numbers(v, 3, "x,y,z"),
               _plain(translate)),
    ActionSpec("rotate", "x,y,z", "rotate by Euler angles in degrees, Rz(z) Ry(y) Rx(x) (splat-transform's -r)",
               lambda v: _numbers(v, 3, "x,y,z"), _plain(lambda s, v: rotate(s, euler_to_rotmat(v)))),
    ActionSpec("scale", "f", "scale uniformly by f about the origin", _positive, _plain(scale)),
    ActionSpec("crop-box", "x,y,z,X,Y,Z", "keep splats whose centre is in the box (min, max corners)", _box,
               _plain(lambda s, v: crop_box(s, v[:3], v[3:]))),
    ActionSpec("crop-sphere", "x,y,z,r", "keep splats whose centre is inside the sphere", _sphere,
               _plain(lambda s, v: crop_sphere(s, v[:3], v[3]))),
    ActionSpec("delete-box", "x,y,z,X,Y,Z", "delete splats whose centre is in the box", _box,
               _plain(lambda s, v: delete(s, in_box(s, v[:3], v[3:])))),
    ActionSpec("keep", "EXPR", "keep splats where EXPR holds, e.g. 'opacity > 0.05'", _expression,
               _plain(lambda s, v: keep(s, v.evaluate(s)))),
    ActionSpec("delete", "EXPR", "delete splats where EXPR holds, e.g. 'scale_max > 0.5'", _expression,
               _plain(lambda s, v: delete(s, v.evaluate(s)))),
    ActionSpec("filter-nan", None, "delete splats with NaN / Inf values or a zero quaternion", _flag,
               _plain(lambda s, v: filter_nan(s))),
    ActionSpec("sh-degree", "D", "drop SH bands above degree D (0-3)", _degree, _plain(filter_sh)),
    ActionSpec("remove-floaters", None, "delete faint, huge and isolated splats", _floater_criteria,
               _remove_floaters),
    ActionSpec("decimate", "N|N%", "merge splats down to N of them (or N% of the count) by moment matching "
               "(splatfield.lod.decimate)", _decimation, _decimate),
    ActionSpec("morton", None, "reorder splats along a Morton (Z-order) curve", _flag,
               _plain(lambda s, v: morton_reorder(s))),
)}


@dataclass(frozen=True)
class ActionResult:
    """What one applied action did: its name, value (as given), splat counts before and after, a note."""

    name: str
    value: Any
    before: int
    after: int
    note: str = ""


def action_spec(name: str) -> ActionSpec:
    """The :class:`ActionSpec` of ``name`` ("crop_box" and "crop-box" alike); ValueError listing the known ones."""
    key = name.replace("_", "-")
    if key not in ACTIONS:
        raise ValueError(f"unknown action {name!r}; actions: {', '.join(ACTIONS)}")
    return ACTIONS[key]


def check_actions(actions: Sequence[tuple[str, Any]]) -> list[tuple[ActionSpec, Any, Any]]:
    """(spec, checked value, value as given) per action; ValueError naming the first bad one."""
    checked = []
    for item in actions:
        if not (isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], str)):
            raise ValueError(f"an action is a (name, value) pair, got {item!r}")
        name, value = item
        spec = action_spec(name)
        try:
            checked.append((spec, spec.coerce(value), value))
        except ValueError as e:
            raise ValueError(f"--{spec.name}: {e}") from None
    return checked


def apply_actions(splats: Splats, actions: Sequence[tuple[str, Any]], frame: str = "ply",
                  on_action: Callable[[ActionResult], None] | None = None) -> Splats:
    """``splats`` after each of ``actions`` in order (see the module's convention).

    Args:
        actions: (name, value) pairs, e.g. ``("crop-box", "-1,-1,-1,1,1,1")`` or ``("scale", 2.0)``.
        frame: "ply" (the scene's own, default) or "playcanvas" (splat-transform's, to take its command
            lines verbatim).
        on_action: called after each action with its :class:`ActionResult` (progress, logs).
    """
    check_frame(frame)
    checked = check_actions(actions)
    current = to_playcanvas_frame(splats) if frame == "playcanvas" else splats
    for spec, value, given in checked:
        before = len(current)
        current, note = spec.run(current, value)
        if on_action is not None:
            on_action(ActionResult(spec.name, given, before, len(current), note))
    return from_playcanvas_frame(current) if frame == "playcanvas" else current
