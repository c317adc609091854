"""The one data structure of splatfield: a set of 3D Gaussians as torch tensors."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import torch
from torch import Tensor

from .errors import SplatValidationError
from .geometry import quat_to_rotmat
from .sh import num_sh_coeffs, sh_degree_from_coeffs

FIELD_NAMES = ("means", "quats", "log_scales", "opacity_logits", "sh")


def row_index(index: Any, n: int, device: torch.device) -> Any:
    """Normalise a row selector over ``n`` rows so that indexing keeps the leading dimension.

    An int becomes a one-row slice (negative ints count from the end; out of range raises IndexError),
    numpy arrays become tensors on ``device``, and a boolean mask must have shape (n,).
    """
    if isinstance(index, (int, np.integer)) and not isinstance(index, bool):
        i = int(index) + (n if index < 0 else 0)
        if not 0 <= i < n:
            raise IndexError(f"index {int(index)} out of range for {n} rows")
        return slice(i, i + 1)
    if isinstance(index, np.ndarray):
        index = torch.from_numpy(index)
    if isinstance(index, Tensor):
        index = index.to(device)
        if index.dtype == torch.bool and index.shape != (n,):
            raise IndexError(f"boolean mask has shape {tuple(index.shape)}, expected ({n},)")
    return index


@dataclass
class Splats:
    """N 3D Gaussians.

    Attributes:
        means: (N, 3) centres.
        quats: (N, 4) rotations as (w, x, y, z); need not be unit length.
        log_scales: (N, 3) natural log of the standard deviations along the local axes.
        opacity_logits: (N,) logit of the opacity; +inf (opacity exactly 1) and -inf are allowed.
        sh: (N, K, 3) spherical-harmonic colour coefficients, K = (d+1)^2, d = 0..3.

    All tensors share one device and floating dtype. ``Splats`` is a plain container: operations
    return new objects and never modify tensors in place.
    """

    means: Tensor
    quats: Tensor
    log_scales: Tensor
    opacity_logits: Tensor
    sh: Tensor

    def __post_init__(self) -> None:
        self._check_shapes()

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_numpy(
        cls,
        means: np.ndarray,
        quats: np.ndarray,
        log_scales: np.ndarray,
        opacity_logits: np.ndarray,
        sh: np.ndarray,
        device: str | torch.device = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> Splats:
        """Build from numpy arrays (copied only where dtype or layout require it)."""
        def t(a: np.ndarray) -> Tensor:
            return torch.as_tensor(np.ascontiguousarray(a), device=device).to(dtype)

        return cls(t(means), t(quats), t(log_scales), t(opacity_logits), t(sh))

    @classmethod
    def empty(cls, sh_degree: int = 0, device: str | torch.device = "cpu",
              dtype: torch.dtype = torch.float32) -> Splats:
        """A set of zero splats."""
        k = num_sh_coeffs(sh_degree)
        z = lambda *s: torch.zeros(*s, device=device, dtype=dtype)  # noqa: E731
        return cls(z(0, 3), z(0, 4), z(0, 3), z(0), z(0, k, 3))

    @staticmethod
    def concat(parts: Sequence[Splats]) -> Splats:
        """Concatenate splat sets; SH of lower degree is zero-padded to the highest degree."""
        if not parts:
            raise ValueError("concat needs at least one Splats")
        degree = max(p.sh_degree for p in parts)
        parts = [p.with_sh_degree(degree) for p in parts]
        return Splats(*(torch.cat([getattr(p, f) for p in parts]) for f in FIELD_NAMES))

    # ------------------------------------------------------------------ basic properties
    def __len__(self) -> int:
        return self.means.shape[0]

    @property
    def num_splats(self) -> int:
        return len(self)

    @property
    def sh_degree(self) -> int:
        return sh_degree_from_coeffs(self.sh.shape[1])

    @property
    def device(self) -> torch.device:
        return self.means.device

    @property
    def dtype(self) -> torch.dtype:
        return self.means.dtype

    def tensors(self) -> dict[str, Tensor]:
        """The five fields by name."""
        return {f: getattr(self, f) for f in FIELD_NAMES}

    # ------------------------------------------------------------------ activated values
    @property
    def scales(self) -> Tensor:
        """(N, 3) standard deviations along the local axes."""
        return self.log_scales.exp()

    @property
    def opacities(self) -> Tensor:
        """(N,) opacities in [0, 1]; logits of +-inf give exactly 1 / 0."""
        return torch.sigmoid(self.opacity_logits)

    @property
    def unit_quats(self) -> Tensor:
        """(N, 4) normalised quaternions (w, x, y, z)."""
        return torch.nn.functional.normalize(self.quats, dim=-1)

    @property
    def rotations(self) -> Tensor:
        """(N, 3, 3) rotation matrices; column j is local axis j in world coordinates."""
        return quat_to_rotmat(self.quats)

    @property
    def covariances(self) -> Tensor:
        """(N, 3, 3) covariance matrices R diag(s^2) R^T."""
        r = self.rotations
        rs = r * self.scales.unsqueeze(-2)
        return rs @ rs.transpose(-1, -2)

    @property
    def colors(self) -> Tensor:
        """(N, 3) view-independent (DC) colour, unclamped."""
        from .sh import sh_to_rgb

        return sh_to_rgb(self.sh[:, 0, :])

    # ------------------------------------------------------------------ structural operations
    def _map(self, fn: Any) -> Splats:
        return Splats(*(fn(getattr(self, f)) for f in FIELD_NAMES))

    def __getitem__(self, index: Any) -> Splats:
        """Select splats by int, slice, index tensor/array or boolean mask; the result is a ``Splats``."""
        index = row_index(index, len(self), self.device)
        return self._map(lambda t: t[index])

    def to(self, device: str | torch.device | None = None, dtype: torch.dtype | None = None) -> Splats:
        """Move / cast every tensor."""
        return self._map(lambda t: t.to(device=device, dtype=dtype))

    def detach(self) -> Splats:
        return self._map(lambda t: t.detach())

    def clone(self) -> Splats:
        return self._map(lambda t: t.clone())

    def requires_grad_(self, requires_grad: bool = True) -> Splats:
        """Return splats whose every tensor is a fresh leaf with ``requires_grad`` set.

        The tensors are detached copies, so gradients of later computations collect on them
        (``splats.means.grad`` etc.) rather than on whatever produced the originals.
        """
        return self._map(lambda t: t.detach().clone().requires_grad_(requires_grad))

    def with_sh_degree(self, degree: int) -> Splats:
        """Truncate or zero-pad the SH coefficients to ``degree``."""
        k = num_sh_coeffs(degree)
        cur = self.sh.shape[1]
        if k == cur:
            return self
        if k < cur:
            sh = self.sh[:, :k]
        else:
            pad = torch.zeros(len(self), k - cur, 3, device=self.device, dtype=self.sh.dtype)
            sh = torch.cat([self.sh, pad], dim=1)
        return Splats(self.means, self.quats, self.log_scales, self.opacity_logits, sh)

    def numpy(self) -> dict[str, np.ndarray]:
        """Detached CPU numpy copies of the five fields."""
        return {f: getattr(self, f).detach().cpu().numpy() for f in FIELD_NAMES}

    # ------------------------------------------------------------------ validation
    def _check_shapes(self) -> None:
        for f in FIELD_NAMES:
            if not isinstance(getattr(self, f), Tensor):
                raise SplatValidationError(f"Splats.{f} must be a torch.Tensor, got {type(getattr(self, f)).__name__}")
        n = self.means.shape[0] if self.means.ndim >= 1 else -1
        expected = {
            "means": (n, 3), "quats": (n, 4), "log_scales": (n, 3), "opacity_logits": (n,),
        }
        for f, shape in expected.items():
            t = getattr(self, f)
            if tuple(t.shape) != shape:
                raise SplatValidationError(f"Splats.{f} has shape {tuple(t.shape)}, expected {shape} (N={n})")
        if self.sh.ndim != 3 or self.sh.shape[0] != n or self.sh.shape[2] != 3:
            raise SplatValidationError(f"Splats.sh has shape {tuple(self.sh.shape)}, expected ({n}, K, 3)")
        try:
            sh_degree_from_coeffs(self.sh.shape[1])
        except ValueError as e:
            raise SplatValidationError(f"Splats.sh: {e}") from None
        devices = {getattr(self, f).device for f in FIELD_NAMES}
        if len(devices) > 1:
            raise SplatValidationError(f"Splats tensors are on different devices: {sorted(map(str, devices))}")

    def validate(self) -> Splats:
        """Check shapes and values; raise :class:`SplatValidationError` naming each bad field.

        NaN is never allowed; +-inf is allowed only in ``opacity_logits`` (opacity exactly 1 or 0).
        Quaternions must have non-zero length. Returns ``self`` so calls can be chained.
        """
        self._check_shapes()
        problems = []
        for f in FIELD_NAMES:
            t = getattr(self, f).detach()
            bad_rows = ~torch.isfinite(t) if f != "opacity_logits" else torch.isnan(t)
            if bad_rows.ndim > 1:
                bad_rows = bad_rows.flatten(1).any(1)
            count = int(bad_rows.sum())
            if count:
                kind = "NaN" if f == "opacity_logits" else "NaN/Inf"
                first = int(bad_rows.nonzero()[0, 0])
                problems.append(f"{f}: {count} of {len(self)} splats have {kind} values (first at index {first})")
        qn = self.quats.detach().norm(dim=-1)
        zero = int((qn == 0).sum())
        if zero:
            problems.append(f"quats: {zero} of {len(self)} splats have a zero-length quaternion")
        if problems:
            raise SplatValidationError("invalid splats: " + "; ".join(problems))
        return self

    def __repr__(self) -> str:
        return f"Splats(n={len(self)}, sh_degree={self.sh_degree}, device={self.device}, dtype={self.dtype})"

    def __eq__(self, other: object) -> bool:  # exact equality of every field
        if not isinstance(other, Splats):
            return NotImplemented
        return all(torch.equal(getattr(self, f.name), getattr(other, f.name)) for f in fields(self))

    __hash__ = None  # type: ignore[assignment]
