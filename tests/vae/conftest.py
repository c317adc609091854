"""Fixtures for the VAE tests.

``splatfield.field`` is written in parallel with the VAE package. When it is not importable yet, a
minimal stand-in following its contract is installed so the VAE tests can run; once the real module
exists the tests use it and this stand-in is never loaded.
"""

from __future__ import annotations

import importlib
import math
import sys
import types
from dataclasses import dataclass

import torch


def _install_field_standin() -> None:
    from splatfield.sh import eval_sh, num_sh_coeffs, sh_basis
    from splatfield.splats import Splats, rotmat_to_quat

    k_sigma = 2.0

    def sphere_template(n_points: int = 144) -> torch.Tensor:
        i = torch.arange(n_points, dtype=torch.float64) + 0.5
        z = 1 - 2 * i / n_points
        r = torch.sqrt(1 - z * z)
        phi = i * math.pi * (3 - math.sqrt(5))
        return torch.stack([r * torch.cos(phi), r * torch.sin(phi), z], -1).float()

    @dataclass
    class Field:
        points: torch.Tensor
        colors: torch.Tensor
        opacity: torch.Tensor
        centers: torch.Tensor
        log_size: torch.Tensor
        sh_degree: int

        def cloud(self) -> torch.Tensor:
            return torch.cat([self.points, self.colors, self.opacity[..., None]], -1)

        @classmethod
        def from_cloud(cls, cloud, centers, log_size, sh_degree):
            return cls(cloud[..., :3], cloud[..., 3:6], cloud[..., 6], centers, log_size, sh_degree)

    def sample(splats, n_points: int = 144) -> Field:
        t = sphere_template(n_points).to(splats.dtype)
        rel = (splats.log_scales - splats.log_scales.amax(-1, keepdim=True)).exp()
        pts = torch.einsum("nij,pj->npi", splats.rotations * rel[:, None, :], t)
        dirs = torch.nn.functional.normalize(pts, dim=-1)
        cols = eval_sh(splats.sh[:, None], dirs) + 0.5
        op = splats.opacities[:, None].expand(-1, n_points)
        log_size = splats.log_scales.amax(-1) + math.log(k_sigma)
        return Field(pts, cols, op, splats.means, log_size, splats.sh_degree)

    def invert(field: Field, sh_degree=None) -> Splats:
        deg = field.sh_degree if sh_degree is None else sh_degree
        p = field.points
        cov = p.transpose(1, 2) @ p / p.shape[1]
        _, vecs = torch.linalg.eigh(cov)
        vecs = vecs.flip(-1)
        vecs = torch.cat([vecs[..., :2], vecs[..., 2:] * torch.linalg.det(vecs)[:, None, None]], -1)
        proj = (p @ vecs).abs().amax(1).clamp_min(1e-12)
        log_scales = proj.log() + field.log_size[:, None] - math.log(k_sigma)
        basis = sh_basis(deg, torch.nn.functional.normalize(p, dim=-1))  # (N, P, K)
        a = basis.transpose(1, 2) @ basis + 1e-4 * torch.eye(num_sh_coeffs(deg))
        sh = torch.linalg.solve(a, basis.transpose(1, 2) @ (field.colors - 0.5))
        o = field.opacity.mean(1).clamp(1e-6, 1 - 1e-6)
        return Splats(field.centers, rotmat_to_quat(vecs), log_scales, torch.logit(o), sh)

    mod = types.ModuleType("splatfield.field")
    mod.Field, mod.sphere_template, mod.sample, mod.invert = Field, sphere_template, sample, invert
    mod.__doc__ = "test stand-in (tests/vae/conftest.py)"
    sys.modules["splatfield.field"] = mod
    import splatfield

    splatfield.field = mod


try:
    importlib.import_module("splatfield.field")
except ImportError:
    _install_field_standin()
