"""Exposure compensation: centred per-photo gains and offsets that recover the photos' own exposures."""

from __future__ import annotations

import pytest
import torch

from splatfield.fit.exposure import ExposureCompensation


def test_a_new_compensation_is_the_identity_and_stays_centred():
    comp = ExposureCompensation(4)
    rgb = torch.rand(5, 6, 3, generator=torch.Generator().manual_seed(0))
    assert torch.equal(comp.apply(rgb, 2), rgb)
    with torch.no_grad():
        comp.log_gain += torch.randn(4, 3)
        comp.offset += torch.randn(4, 3)
    gain, offset = comp.gains_and_offsets()
    torch.testing.assert_close(gain.log().mean(0), torch.zeros(3), atol=1e-6, rtol=0)
    torch.testing.assert_close(offset.mean(0), torch.zeros(3), atol=1e-6, rtol=0)


def test_learnt_gains_and_offsets_are_the_photos_exposures():
    g = torch.Generator().manual_seed(1)
    views = 5
    true_log_gain = 0.2 * torch.randn(views, 3, generator=g)
    true_log_gain -= true_log_gain.mean(0)
    true_offset = 0.03 * torch.randn(views, 3, generator=g)
    true_offset -= true_offset.mean(0)
    scene = torch.rand(16, 16, 3, generator=g)
    photos = [scene * true_log_gain[v].exp() + true_offset[v] for v in range(views)]
    comp = ExposureCompensation(views, lr=0.01)
    for step in range(3000):
        v = step % views
        loss = (comp.apply(scene, v) - photos[v]).square().mean()
        loss.backward()
        comp.step()
        comp.zero_grad()
    gain, offset = comp.gains_and_offsets()
    torch.testing.assert_close(gain.log(), true_log_gain, atol=5e-3, rtol=0)
    torch.testing.assert_close(offset, true_offset, atol=5e-3, rtol=0)


def test_state_round_trips():
    comp = ExposureCompensation(3)
    loss = comp.apply(torch.ones(2, 2, 3), 1).sum()
    loss.backward()
    comp.step()
    other = ExposureCompensation(3)
    other.load_state_tensors(comp.state_tensors())
    for a, b in zip(comp.gains_and_offsets(), other.gains_and_offsets(), strict=True):
        assert torch.equal(a, b)
    assert torch.equal(comp.optimizer.state[comp.log_gain]["exp_avg"], other.optimizer.state[other.log_gain]["exp_avg"])


def test_no_photos_is_an_error():
    with pytest.raises(ValueError, match="at least one photo"):
        ExposureCompensation(0)
