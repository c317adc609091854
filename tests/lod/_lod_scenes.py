"""Small scenes for the lod tests."""

from __future__ import annotations

import math

import torch

from splatfield import Splats
from splatfield.example import random_splats


def small_scene(n: int = 300, sh_degree: int = 1, seed: int = 0) -> Splats:
    """``n`` random Gaussians in the unit cube, opacities 0.12..0.98."""
    return random_splats(n, sh_degree, seed=seed, log_scale_range=(-3.5, -2.5))


def grid_scene(side: int = 8, sh_degree: int = 0) -> Splats:
    """A flat side x side grid of identical round discs in the z = 0 plane, opacity 0.9, spacing 0.1."""
    u, v = torch.meshgrid(torch.arange(side) * 0.1, torch.arange(side) * 0.1, indexing="ij")
    n = side * side
    means = torch.stack([u.reshape(-1), v.reshape(-1), torch.zeros(n)], 1)
    sh = torch.zeros(n, (sh_degree + 1) ** 2, 3)
    sh[:, 0] = 0.5
    return Splats(means=means, quats=torch.tensor([[1.0, 0, 0, 0]]).repeat(n, 1),
                  log_scales=torch.tensor([[math.log(0.05), math.log(0.05), math.log(0.005)]]).repeat(n, 1),
                  opacity_logits=torch.full((n,), math.log(0.9 / 0.1)), sh=sh)


def leaves_under(tree, rows) -> list[int]:
    """The leaf nodes below the nodes ``rows`` of a MergeTree (a node that is a leaf counts itself), sorted."""
    out, stack = [], list(rows)
    while stack:
        k = stack.pop()
        if tree.children[k, 0] < 0:
            out.append(k)
        else:
            stack.extend(tree.children[k])
    return sorted(out)
