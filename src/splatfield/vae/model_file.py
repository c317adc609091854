"""Where a model's weights live: shipped names, model files and training folders."""

from __future__ import annotations

import json
from pathlib import Path

PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"
SHIPPED_NAMES = ("sfvae-sh0", "sfvae-sh3", "param-sh0", "param-sh3")


def available_models() -> list[str]:
    """Shipped model names whose weights are present in ``splatfield/vae/pretrained/``."""
    return [n for n in SHIPPED_NAMES if (PRETRAINED_DIR / f"{n}.safetensors").exists()]


def resolve_model_file(name_or_path: str | Path) -> tuple[Path, str]:
    """(weights file, display stem) of a shipped name, a model file or a training folder."""
    path = Path(name_or_path)
    if path.is_file():
        return path, path.stem
    if path.is_dir():
        if (path / "model.safetensors").exists():
            return path / "model.safetensors", path.name
        latest = path / "latest.json"
        if latest.exists():
            ckpt = path / json.loads(latest.read_text())["dir"] / "model.safetensors"
            return ckpt, f"{path.name}-{ckpt.parent.name}"
        raise FileNotFoundError(f"{path} holds neither model.safetensors nor a training checkpoint")
    name = str(name_or_path)
    if name in SHIPPED_NAMES and (PRETRAINED_DIR / f"{name}.safetensors").exists():
        return PRETRAINED_DIR / f"{name}.safetensors", name
    have = ", ".join(available_models()) or "none installed"
    raise FileNotFoundError(
        f"no VAE model {name!r}: not a file or training folder, and not a shipped model "
        f"(shipped names: {', '.join(SHIPPED_NAMES)}; available here: {have})")
