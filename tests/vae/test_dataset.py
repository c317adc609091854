"""LatentDataset: loading latent files with labels, batching, and refusing inconsistent inputs."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from splatfield.vae import Latents
from splatfield.vae.dataset import NO_LABEL, LatentDataset, LatentDatasetError, save_latents


def latents(n: int, seed: int, model_id: str = "m@1", d: int = 4) -> Latents:
    g = torch.Generator().manual_seed(seed)
    return Latents(torch.randn(n, 3, generator=g), torch.randn(n, generator=g), torch.randn(n, d, generator=g), 0,
                   model_id)


def test_labels_array_and_per_file_labels(tmp_path):
    save_latents(latents(5, 0), tmp_path / "a.npz", labels=[0, 1, 0, 1, 2])
    save_latents(latents(3, 1), tmp_path / "b.npz", labels=7)
    ds = LatentDataset([tmp_path / "a.npz", tmp_path / "b.npz"])
    assert len(ds) == 8 and ds.latent_dim == 4 and ds.num_classes == 8
    assert ds.labels.tolist() == [0, 1, 0, 1, 2, 7, 7, 7] and ds.file_index.tolist() == [0] * 5 + [1] * 3
    z, label = ds[6]
    assert torch.equal(z, latents(3, 1).z[1]) and label.item() == 7
    over = LatentDataset([tmp_path / "a.npz", tmp_path / "b.npz"], labels=[3, 4])
    assert over.labels.tolist() == [3] * 5 + [4] * 3


def test_plain_latents_file_and_dict_items(tmp_path):
    lat = latents(6, 2)
    lat.save(tmp_path / "plain.npz")  # written by Latents.save: no labels
    ds = LatentDataset(tmp_path / "plain.npz", as_dict=True)
    item = ds[2]
    assert set(item) == {"z", "center", "log_size", "label"} and item["label"].item() == NO_LABEL
    assert torch.equal(item["center"], lat.centers[2]) and torch.equal(item["log_size"], lat.log_size[2])
    back = ds.latents()
    assert torch.equal(back.z, lat.z) and back.model_id == lat.model_id and back.sh_degree == 0


def test_dataloader_batches(tmp_path):
    save_latents(latents(10, 0), tmp_path / "a.npz", labels=0)
    save_latents(latents(7, 1), tmp_path / "b.npz", labels=1)
    loader = DataLoader(LatentDataset([tmp_path / "a.npz", tmp_path / "b.npz"]), batch_size=4, shuffle=True,
                        generator=torch.Generator().manual_seed(0))
    batches = list(loader)
    assert len(batches) == 5
    z, y = batches[0]
    assert z.shape == (4, 4) and z.dtype == torch.float32 and y.dtype == torch.int64
    assert sorted(torch.cat([b[1] for b in batches]).tolist()) == [0] * 10 + [1] * 7
    dict_loader = DataLoader(LatentDataset(tmp_path / "a.npz", as_dict=True), batch_size=3)
    first = next(iter(dict_loader))
    assert first["z"].shape == (3, 4) and first["center"].shape == (3, 3) and first["label"].tolist() == [0] * 3


def test_inconsistent_inputs_are_refused(tmp_path):
    save_latents(latents(3, 0, "m@1"), tmp_path / "a.npz")
    save_latents(latents(3, 0, "other@2"), tmp_path / "b.npz")
    with pytest.raises(LatentDatasetError, match="different models"):
        LatentDataset([tmp_path / "a.npz", tmp_path / "b.npz"])
    with pytest.raises(LatentDatasetError, match="per-file labels"):
        LatentDataset([tmp_path / "a.npz"], labels=[0, 1])
    with pytest.raises(LatentDatasetError, match="one label per latent"):
        save_latents(latents(3, 0), tmp_path / "c.npz", labels=[0, 1])
    np.savez(tmp_path / "junk.npz", z=np.zeros((2, 4)))
    with pytest.raises(LatentDatasetError, match="missing"):
        LatentDataset(tmp_path / "junk.npz")
    with pytest.raises(LatentDatasetError):
        LatentDataset([])
