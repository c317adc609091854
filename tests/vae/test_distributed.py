"""Training on 2 processes (gloo, CPU): averaged gradients equal one process's on the union of the batches;
a 2-process run writes its model and resumes on another number of processes."""

from __future__ import annotations

import json

import pytest
import torch
from _ddp_ranks import gradients, rank_batch, save_rank_gradients

from splatfield.splats import Splats
from splatfield.vae import distributed
from splatfield.vae.train import TrainConfig, train

TINY = dict(latent_dim=4, n_points=96, encoder_widths=[8, 8], decoder_width=8, batch_size=16, val_size=4,
            val_every=4, ckpt_every=2, log_every=1, warmup_steps=2, loss="chamfer")


@pytest.mark.parametrize("model", ["sfvae", "param"])
def test_two_processes_average_to_the_union_batch_gradient(tmp_path, model):
    config = TrainConfig(**TINY, model=model, steps=1)
    distributed.launch(save_rank_gradients, 2, "gloo", config, str(tmp_path / "grads.pt"))
    averaged = torch.load(tmp_path / "grads.pt")
    union = Splats.concat([rank_batch(config, r, 2) for r in range(2)])
    single = gradients(config, union)
    assert set(averaged) == set(single)
    for name, g in single.items():
        torch.testing.assert_close(averaged[name], g, rtol=1e-4, atol=1e-6, msg=name)
    # and the ranks really drew different Gaussians: rank 0's gradient alone is another one
    alone = gradients(config, rank_batch(config, 0, 2))
    assert any(not torch.allclose(alone[n], single[n], rtol=1e-3, atol=1e-6) for n in single)


def test_a_two_process_run_resumes_on_one(tmp_path):
    config = TrainConfig(**TINY, steps=6)
    path = train(config, tmp_path, progress=False, stop_after=4, nproc=2)
    assert path.parent.name == "step-0000004"
    assert json.loads((tmp_path / "provenance.json").read_text())["processes"] == 2
    final = train(config, tmp_path, progress=False, nproc=1)
    assert final == tmp_path / "model.safetensors" and final.exists()
    rows = (tmp_path / "log.csv").read_text().splitlines()
    assert [int(r.split(",")[0]) for r in rows[1:]] == [1, 2, 3, 4, 5, 6]


def test_the_batch_must_divide_among_the_processes(tmp_path):
    with pytest.raises(ValueError, match="does not divide among 3 processes"):
        train(TrainConfig(**TINY, steps=2), tmp_path, progress=False, nproc=3)
