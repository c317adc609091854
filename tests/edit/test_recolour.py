"""Tests of splatfield.edit.recolour."""

from __future__ import annotations

import pytest
import torch

from splatfield.edit import colour_by_label
from splatfield.palette import PALETTE
from splatfield.sh import sh_to_rgb
from splatfield.vae.data import random_training_splats


def test_colour_by_label_paints_the_palette_colour_at_sh_degree_0():
    s = random_training_splats(30, 3, torch.Generator().manual_seed(0))
    labels = torch.arange(30) % 12  # labels past the palette wrap around
    out = colour_by_label(s, labels)
    assert out.sh_degree == 0
    torch.testing.assert_close(sh_to_rgb(out.sh[:, 0]), torch.tensor(PALETTE)[labels % len(PALETTE)], atol=1e-6,
                               rtol=0)
    assert torch.equal(out.means, s.means) and torch.equal(out.opacity_logits, s.opacity_logits)
    with pytest.raises(ValueError, match="shape"):
        colour_by_label(s, labels[:5])
    with pytest.raises(ValueError, match="non-negative"):
        colour_by_label(s, labels - 1)
