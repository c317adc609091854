"""The validation scenes V of docs/PROTOCOL.md section 1, and the training half of the fitted scenes.

V's scenes, in this order (a scene whose file is missing is skipped, and the reason is kept in
:attr:`ValidationSet.skipped`):

* the generated scenes the caller passes (``benchmarks/validation_scenes.py``'s ``validation_set()``; the
  package does not import benchmark code), named ``gen/<name>``;
* ``tiny_sh3``: ``$SPLATFIELD_DATA/scenes/tiny_sh3.compressed.ply``, a real 64-splat SH-3 scene
  (PlayCanvas's test asset, not evaluation data), whole: it is too small to split;
* per fitted scene ``<val_dir>/<name>.ply`` (``temple``, ``figurine``: made by ``splatfield fit``, see
  PROTOCOL.md): its *validation half* ``fit/<name>`` and that half turned by ``splatfield edit --rotate
  90,0,0`` and ``0,90,0`` (``fit/<name>/rx90``, ``fit/<name>/ry90``: the same content with other world-frame
  SH bands).

The halves (:func:`split_half`): a permutation of the splats drawn from ``torch.Generator().manual_seed(0)``;
its first ``N // 2`` entries are the training half (the pool of ``TrainConfig.pool_paths``, written by
:func:`write_training_pool`), the rest the validation half. Both halves keep the file's splat order.

Evaluation data (E) never enters: every scene is checked by name (:func:`check_not_evaluation`), and a
fitted file whose bytes equal one of E's files in ``$SPLATFIELD_DATA/scenes`` is refused too.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import torch

from ..errors import SplatfieldError
from ..splats import Splats
from .provenance import file_sha256

# PROTOCOL.md section 1: the shared scenes no choice may look at (biker.spz is biker in another format).
EVALUATION_SCENES = ("biker.compressed.ply", "biker.spz", "tile_lod1_sh3.ply", "tile_lod2_sh3.ply",
                     "fruit_drops_sh3.ply")
TINY_SCENE = "tiny_sh3.compressed.ply"
FITTED_SCENES = ("temple", "figurine")
# suffix -> Euler angles in degrees, as `splatfield edit --rotate X,Y,Z` takes them
ROTATIONS = {"rx90": (90.0, 0.0, 0.0), "ry90": (0.0, 90.0, 0.0)}
SPLIT_SEED = 0


class EvaluationDataError(SplatfieldError, ValueError):
    """An evaluation scene (PROTOCOL.md's E) was offered as validation or training data."""


def _stem(name: str) -> str:
    """``biker.compressed.ply`` -> ``biker``; ``gen/tile_lod1_sh3`` -> ``tile_lod1_sh3``."""
    return Path(name).name.lower().split(".")[0]


_EVALUATION_STEMS = {_stem(n) for n in EVALUATION_SCENES}


def check_not_evaluation(name: str | Path) -> None:
    """Raise :class:`EvaluationDataError` if ``name`` (a file name, path or scene name) is an evaluation scene.

    Matched on the file name without its extensions, case-insensitively, so ``biker.ply``, ``runs/biker.spz``
    and ``FRUIT_DROPS_SH3`` are refused as well.
    """
    if _stem(str(name)) in _EVALUATION_STEMS:
        raise EvaluationDataError(f"{name} is an evaluation scene ({', '.join(EVALUATION_SCENES)}): it may not be "
                                  "used for validation or training (docs/PROTOCOL.md section 1)")


def _check_not_evaluation_bytes(path: Path, data_dir: Path | None) -> None:
    """Refuse a file that is a byte copy of one of E's files (a renamed copy would pass the name check)."""
    if data_dir is None:
        return
    size = path.stat().st_size
    for name in EVALUATION_SCENES:
        ref = data_dir / "scenes" / name
        if ref.is_file() and ref.stat().st_size == size and ref.read_bytes() == path.read_bytes():
            raise EvaluationDataError(f"{path} is a copy of the evaluation scene {ref}: it may not be used for "
                                      "validation or training (docs/PROTOCOL.md section 1)")


def split_half(splats: Splats, seed: int = SPLIT_SEED) -> tuple[Splats, Splats]:
    """(training half, validation half) of ``splats``, see the module doc; together they hold every splat once."""
    n = len(splats)
    perm = torch.randperm(n, generator=torch.Generator().manual_seed(seed))
    train_rows, val_rows = perm[: n // 2].sort().values, perm[n // 2:].sort().values
    return splats[train_rows], splats[val_rows]


def rotated(splats: Splats, degrees: Sequence[float]) -> Splats:
    """``splats`` as ``splatfield edit IN OUT --rotate X,Y,Z`` turns them (positions, rotations, SH bands)."""
    from ..edit.actions import apply_actions

    return apply_actions(splats, [("rotate", tuple(float(d) for d in degrees))])


@dataclass
class ValidationSet:
    """V's scenes by name, where each came from, the SHA-256 of every file read, and what was skipped and why."""

    scenes: dict[str, Splats] = field(default_factory=dict)
    sources: dict[str, str] = field(default_factory=dict)
    files: dict[str, str] = field(default_factory=dict)  # path -> SHA-256 (a remade fitted scene can be checked)
    skipped: list[str] = field(default_factory=list)

    def add(self, name: str, splats: Splats, source: str) -> None:
        check_not_evaluation(name)
        self.scenes[name] = splats
        self.sources[name] = source


def _load_scene(path: Path) -> Splats:
    from ..io import load

    # Training and evaluation use the Gaussians only; files from different tools carry different extras.
    return load(path).without_extras()


def fitted_paths(val_dir: str | Path | None, names: Sequence[str] = FITTED_SCENES) -> dict[str, Path]:
    """``{name: val_dir/name.ply}`` for the fitted scenes present (each checked against E by name)."""
    if val_dir is None:
        return {}
    out = {}
    for name in names:
        check_not_evaluation(name)
        path = Path(val_dir) / f"{name}.ply"
        if path.is_file():
            out[name] = path
    return out


def build_validation_set(
    generated: Mapping[str, Splats] | None = None,
    data_dir: str | Path | None = None,
    val_dir: str | Path | None = None,
    fitted: Sequence[str] = FITTED_SCENES,
    log: Callable[[str], None] | None = None,
) -> ValidationSet:
    """V's scenes (see the module doc).

    Args:
        generated: name -> generated scene (``validation_scenes.validation_set()``), or None for none.
        data_dir: the shared data folder (``$SPLATFIELD_DATA``) holding ``scenes/tiny_sh3.compressed.ply``.
        val_dir: the folder of the fitted scenes (``runs/val``).
        fitted: the fitted scene names looked for in ``val_dir``.
        log: told about every scene added or skipped (e.g. ``print``).

    Raises:
        EvaluationDataError: a generated name or fitted name is an evaluation scene's, or a fitted file is a
            copy of one.
    """
    say = log or (lambda _msg: None)
    data = Path(data_dir) if data_dir is not None else None
    out = ValidationSet()
    for name, splats in (generated or {}).items():
        out.add(f"gen/{name}", splats, "benchmarks/validation_scenes.py validation_set()")
    tiny = data / "scenes" / TINY_SCENE if data is not None else None
    if tiny is not None and tiny.is_file():
        out.add("tiny_sh3", _load_scene(tiny), str(tiny))
        out.files[str(tiny)] = file_sha256(tiny)
    else:
        out.skipped.append(f"tiny_sh3: {tiny or TINY_SCENE} not found (set SPLATFIELD_DATA to the shared data folder)")
    present = fitted_paths(val_dir, fitted)
    for name in fitted:
        path = present.get(name)
        if path is None:
            where = Path(val_dir) / f"{name}.ply" if val_dir is not None else f"<--val-dir>/{name}.ply"
            out.skipped.append(f"fit/{name}: {where} not found (make it with the `splatfield fit` command of "
                               "docs/PROTOCOL.md section 1)")
            continue
        _check_not_evaluation_bytes(path, data)
        out.files[str(path)] = file_sha256(path)
        _, half = split_half(_load_scene(path))
        source = f"{path}, validation half (seed {SPLIT_SEED})"
        out.add(f"fit/{name}", half, source)
        for suffix, degrees in ROTATIONS.items():
            out.add(f"fit/{name}/{suffix}", rotated(half, degrees),
                    f"{source}, --rotate {','.join(f'{d:g}' for d in degrees)}")
    for name in out.scenes:
        say(f"V: {name} ({len(out.scenes[name]):,} splats, SH {out.scenes[name].sh_degree}) from {out.sources[name]}")
    for msg in out.skipped:
        say(f"V: skipped {msg}")
    return out


def write_training_pool(val_dir: str | Path | None, out_dir: str | Path, data_dir: str | Path | None = None,
                        fitted: Sequence[str] = FITTED_SCENES) -> list[Path]:
    """Write the training half of each fitted scene present to ``out_dir/<name>.train.ply`` -> the paths.

    The halves are remade on every call from the fitted files (deterministic: the same file gives the same
    half), so a remade fitted scene cannot leave a stale pool behind; ``TrainConfig.pool_paths`` takes them
    and the run's provenance records their SHA-256.
    """
    from ..io import save

    out_paths = []
    for name, path in fitted_paths(val_dir, fitted).items():
        _check_not_evaluation_bytes(path, Path(data_dir) if data_dir is not None else None)
        train_half, _ = split_half(_load_scene(path))
        dest = Path(out_dir) / f"{name}.train.ply"
        dest.parent.mkdir(parents=True, exist_ok=True)
        save(train_half, dest)
        out_paths.append(dest)
    return out_paths


__all__ = ["EVALUATION_SCENES", "FITTED_SCENES", "ROTATIONS", "SPLIT_SEED", "TINY_SCENE", "EvaluationDataError",
           "ValidationSet", "build_validation_set", "check_not_evaluation", "fitted_paths", "rotated", "split_half",
           "write_training_pool"]
