"""Latents as a training set: ``.npz`` files written by ``Latents.save`` (or :func:`save_latents`, which adds
per-Gaussian labels) loaded as a ``torch.utils.data.Dataset`` for downstream models.

Example::

    codec = vae.load("sfvae-sh0")
    save_latents(codec.encode(scene_a), "a.npz", labels=0)
    save_latents(codec.encode(scene_b), "b.npz", labels=1)
    ds = LatentDataset(["a.npz", "b.npz"])               # items: (z (D,), label ())
    loader = torch.utils.data.DataLoader(ds, batch_size=256, shuffle=True)
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from torch import Tensor
from torch.utils.data import Dataset

from .._atomic import atomic_write
from ..errors import SplatfieldError
from .codec import Latents

NO_LABEL = -1  # label of Gaussians whose file has neither a labels array nor a per-file label


class LatentDatasetError(SplatfieldError, ValueError):
    """Latent files that cannot form one dataset (missing arrays, mixed models, bad labels)."""


def save_latents(latents: Latents, path: str | os.PathLike, labels: int | Sequence[int] | Tensor | None = None) -> None:
    """Write latents as ``Latents.save`` does, plus an optional int64 ``labels`` array, atomically.

    Args:
        latents: N latents.
        labels: one int for every Gaussian, or (N,) ints, or None (no labels array).
    """
    arrays = {
        "centers": latents.centers.detach().cpu().float().numpy(),
        "log_size": latents.log_size.detach().cpu().float().numpy(),
        "z": latents.z.detach().cpu().float().numpy(),
        "sh_degree": np.array(latents.sh_degree, dtype=np.int64),
        "model_id": np.array(latents.model_id),
    }
    if labels is not None:
        lab = np.asarray(labels.cpu() if isinstance(labels, Tensor) else labels, dtype=np.int64)
        lab = np.full(len(latents), int(lab)) if lab.ndim == 0 else lab.ravel()
        if lab.shape != (len(latents),):
            raise LatentDatasetError(f"need one label per latent: {len(latents)} latents, {lab.size} labels")
        arrays["labels"] = lab
    with atomic_write(path) as f:
        np.savez(f, **arrays)


class LatentDataset(Dataset):
    """Gaussians' latents from one or several ``.npz`` files, with labels.

    Args:
        paths: one file or several (concatenated in order).
        labels: optional per-file labels (one int per file); they override a ``labels`` array in the file.
            Without either, a file's Gaussians get :data:`NO_LABEL`.
        as_dict: items as ``{"z", "center", "log_size", "label"}`` instead of ``(z, label)``.

    Attributes:
        z: (N, D) float32; centers: (N, 3); log_size: (N,); labels: (N,) int64; file_index: (N,) int64.
        model_id, sh_degree: shared by every file (files of different models cannot be mixed).
    """

    def __init__(self, paths: str | os.PathLike | Sequence[str | os.PathLike], labels: Sequence[int] | None = None,
                 as_dict: bool = False) -> None:
        paths = [paths] if isinstance(paths, (str, os.PathLike)) else list(paths)
        if not paths:
            raise LatentDatasetError("LatentDataset needs at least one .npz file")
        if labels is not None and len(labels) != len(paths):
            raise LatentDatasetError(f"{len(labels)} per-file labels for {len(paths)} files")
        self.paths = [Path(p) for p in paths]
        self.as_dict = as_dict
        z, centers, log_size, labs, index = [], [], [], [], []
        self.model_id: str | None = None
        self.sh_degree: int | None = None
        for i, path in enumerate(self.paths):
            with np.load(path, allow_pickle=False) as d:
                missing = [k for k in ("centers", "log_size", "z", "sh_degree", "model_id") if k not in d]
                if missing:
                    raise LatentDatasetError(f"{path}: not a latents file (missing {', '.join(missing)})")
                model_id, degree = str(d["model_id"]), int(d["sh_degree"])
                if self.model_id is None:
                    self.model_id, self.sh_degree = model_id, degree
                elif model_id != self.model_id:
                    raise LatentDatasetError(f"{path} was written by model {model_id!r}, {self.paths[0]} by "
                                             f"{self.model_id!r}: latents of different models do not share a space")
                n = len(d["z"])
                if labels is not None:
                    lab = np.full(n, int(labels[i]), dtype=np.int64)
                elif "labels" in d:
                    lab = d["labels"].astype(np.int64)
                    if lab.shape != (n,):
                        raise LatentDatasetError(f"{path}: labels has shape {lab.shape}, expected ({n},)")
                else:
                    lab = np.full(n, NO_LABEL, dtype=np.int64)
                z.append(torch.from_numpy(d["z"].astype(np.float32)))
                centers.append(torch.from_numpy(d["centers"].astype(np.float32)))
                log_size.append(torch.from_numpy(d["log_size"].astype(np.float32)))
                labs.append(torch.from_numpy(lab))
                index.append(torch.full((n,), i, dtype=torch.int64))
        self.z, self.centers, self.log_size = torch.cat(z), torch.cat(centers), torch.cat(log_size)
        self.labels, self.file_index = torch.cat(labs), torch.cat(index)

    def __len__(self) -> int:
        return len(self.z)

    @property
    def latent_dim(self) -> int:
        return self.z.shape[1]

    @property
    def num_classes(self) -> int:
        """1 + the largest label (0 if there are no labels)."""
        return int(self.labels.max()) + 1 if len(self) and int(self.labels.max()) >= 0 else 0

    def __getitem__(self, i: int) -> tuple[Tensor, Tensor] | dict[str, Tensor]:
        if self.as_dict:
            return {"z": self.z[i], "center": self.centers[i], "log_size": self.log_size[i], "label": self.labels[i]}
        return self.z[i], self.labels[i]

    def latents(self) -> Latents:
        """All items as one :class:`Latents` (e.g. to decode them)."""
        return Latents(self.centers, self.log_size, self.z, int(self.sh_degree), str(self.model_id))


__all__ = ["NO_LABEL", "LatentDataset", "LatentDatasetError", "save_latents"]
