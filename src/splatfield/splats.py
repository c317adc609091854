"""The one data structure of splatfield: a set of 3D Gaussians as torch tensors."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
import torch
from torch import Tensor

from .errors import SplatValidationError
from .geometry import quat_to_rotmat
from .sh import num_sh_coeffs, sh_degree_from_coeffs

FIELD_NAMES = ("means", "quats", "log_scales", "opacity_logits", "sh")
_ALL_FIELDS = (*FIELD_NAMES, "extras")


def is_extras_name(name: object) -> bool:
    """Whether ``name`` can name a ``Splats.extras`` column: an identifier other than the field names."""
    return isinstance(name, str) and name.isidentifier() and name not in _ALL_FIELDS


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


def _rebuild(tensors: dict[str, Tensor], extras: dict[str, Tensor]) -> Splats:
    return Splats(**tensors, extras=extras)


@dataclass(frozen=True, kw_only=True, eq=False)
class Splats:
    """N 3D Gaussians.

    Attributes:
        means: (N, 3) centres.
        quats: (N, 4) rotations as (w, x, y, z); need not be unit length.
        log_scales: (N, 3) natural log of the standard deviations along the local axes.
        opacity_logits: (N,) logit of the opacity; +inf (opacity exactly 1) and -inf are allowed.
        sh: (N, K, 3) spherical-harmonic colour coefficients, K = (d+1)^2, d = 0..3.
        extras: per-splat columns beyond the Gaussians (labels, LOD levels, masks, a file's unknown
            vertex properties): name -> tensor with leading dimension N, any dtype, on the splats'
            device. Names are identifiers other than the five field names. Read-only.

    Convention:
        - World frame: the scene's frame as stored in graphdeco-inria PLY files, which is COLMAP's: a
          camera with ``world_to_camera`` = identity sits at the origin and sees x to the right, y down
          and z forward (OpenCV axes, see :class:`~splatfield.camera.Camera`). Readers of other formats
          convert into it (SPZ's RUB frame is flipped in y and z).
        - Units: the scene's own length unit, whatever its reconstruction used; ``means`` and
          ``exp(log_scales)`` share it.
        - ``quats`` are (w, x, y, z); the rotation is that of the normalised quaternion, so ``c * q``
          for any c != 0 (``-q`` included) is the same rotation. Column j of :attr:`rotations` is local
          axis j in world coordinates (rotation conventions: :mod:`splatfield.geometry`).
        - ``log_scales`` are natural logs of standard deviations, so :attr:`covariances` is
          R diag(exp(2 log_scales)) R^T.
        - ``opacity_logits`` are logits: opacity = sigmoid(logit); +inf / -inf give exactly 1 / 0.
        - ``sh`` follow graphdeco-inria's real basis and signs (:mod:`splatfield.sh`); ``sh[:, 0]`` is
          the DC term and colour = max(sum_k sh[:, k] Y_k(d) + 0.5, 0), d = normalize(mean - camera centre).

    The five fields share one device and floating dtype; extras keep their own dtypes. ``Splats`` is
    frozen: fields cannot be reassigned and operations return new objects; build variants with
    :meth:`replace`, :meth:`with_extras` and :meth:`without_extras`. Construction is by keyword only:
    ``means`` and ``log_scales`` have the same shape, so a positional swap would pass validation.
    """

    means: Tensor
    quats: Tensor
    log_scales: Tensor
    opacity_logits: Tensor
    sh: Tensor
    extras: Mapping[str, Tensor] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._check_shapes()
        # A read-only view of a private copy: a frozen Splats keeps its columns even if the caller's dict changes.
        object.__setattr__(self, "extras", MappingProxyType(self._checked_extras(self.extras)))

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_numpy(
        cls,
        *,
        means: np.ndarray,
        quats: np.ndarray,
        log_scales: np.ndarray,
        opacity_logits: np.ndarray,
        sh: np.ndarray,
        device: str | torch.device = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> Splats:
        """Build from numpy arrays (copied only where dtype or layout require it); keywords only, as ``Splats``."""
        def t(a: np.ndarray) -> Tensor:
            return torch.as_tensor(np.ascontiguousarray(a), device=device).to(dtype)

        return cls(means=t(means), quats=t(quats), log_scales=t(log_scales), opacity_logits=t(opacity_logits),
                   sh=t(sh))

    @classmethod
    def empty(cls, sh_degree: int = 0, device: str | torch.device = "cpu",
              dtype: torch.dtype = torch.float32) -> Splats:
        """A set of zero splats."""
        k = num_sh_coeffs(sh_degree)
        z = lambda *s: torch.zeros(*s, device=device, dtype=dtype)  # noqa: E731
        return cls(means=z(0, 3), quats=z(0, 4), log_scales=z(0, 3), opacity_logits=z(0), sh=z(0, k, 3))

    @staticmethod
    def concat(parts: Sequence[Splats]) -> Splats:
        """Concatenate splat sets; SH of lower degree is zero-padded to the highest degree.

        Every part must carry the same extras (names, dtypes and trailing shapes): there is no fill value
        that is safe for every column (0 is a real label, NaN does not exist for integers), so a
        mismatch raises :class:`SplatValidationError`; align the parts with :meth:`with_extras` or
        :meth:`without_extras` first. The result's extras are in the first part's order.
        """
        if not parts:
            raise ValueError("concat needs at least one Splats")
        degree = max(p.sh_degree for p in parts)
        parts = [p.with_sh_degree(degree) for p in parts]
        first = parts[0].extras
        for i, p in enumerate(parts[1:], start=1):
            if p.extras.keys() != first.keys():
                raise SplatValidationError(
                    f"Splats.concat: part {i} has extras {sorted(p.extras)} but part 0 has {sorted(first)}; "
                    "align them with with_extras() / without_extras()"
                )
            for name, col in p.extras.items():
                if (col.dtype, col.shape[1:]) != (first[name].dtype, first[name].shape[1:]):
                    raise SplatValidationError(
                        f"Splats.concat: extras[{name!r}] is {col.dtype} {tuple(col.shape[1:])} per splat in part {i} "
                        f"but {first[name].dtype} {tuple(first[name].shape[1:])} in part 0"
                    )
        return Splats(
            **{f: torch.cat([getattr(p, f) for p in parts]) for f in FIELD_NAMES},
            extras={name: torch.cat([p.extras[name] for p in parts]) for name in first},
        )

    def replace(self, **changes: Any) -> Splats:
        """A copy with the given fields (any of the five and ``extras``) replaced, validated like ``Splats(...)``.

        Raises:
            TypeError: a name that is not a field (all such names are listed).
            SplatValidationError: the result's shapes or devices do not fit together.
        """
        unknown = [name for name in changes if name not in _ALL_FIELDS]
        if unknown:
            raise TypeError(
                f"Splats.replace() got unknown field(s) {', '.join(unknown)}; "
                f"the fields are {', '.join(_ALL_FIELDS)}"
            )
        return dataclasses.replace(self, **changes)

    def with_extras(self, **columns: Tensor) -> Splats:
        """A copy with these extras columns added (or replaced, where a name exists already)."""
        return self.replace(extras={**self.extras, **columns})

    def without_extras(self, *names: str) -> Splats:
        """A copy without the named extras columns; with no names, without any.

        Raises:
            KeyError: a name that is not an extras column (all such names are listed).
        """
        missing = [n for n in names if n not in self.extras]
        if missing:
            raise KeyError(f"no extras column(s) {', '.join(map(repr, missing))}; have {sorted(self.extras)}")
        drop = set(names) if names else set(self.extras)
        return self.replace(extras={k: v for k, v in self.extras.items() if k not in drop})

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
        """The five fields by name (not the extras)."""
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
    def _map(self, fn: Callable[[Tensor], Tensor], extras_fn: Callable[[Tensor], Tensor] | None = None) -> Splats:
        """Apply ``fn`` to the five fields and ``extras_fn`` (default ``fn``) to every extras column."""
        extras_fn = fn if extras_fn is None else extras_fn
        return Splats(**{f: fn(getattr(self, f)) for f in FIELD_NAMES},
                      extras={name: extras_fn(col) for name, col in self.extras.items()})

    def __getitem__(self, index: Any) -> Splats:
        """Select splats (and their extras rows) by int, slice, index tensor/array or boolean mask."""
        index = row_index(index, len(self), self.device)
        return self._map(lambda t: t[index])

    def to(self, device: str | torch.device | None = None, dtype: torch.dtype | None = None) -> Splats:
        """Move every tensor to ``device``; cast the five fields (not the extras, whose dtypes carry meaning)."""
        return self._map(lambda t: t.to(device=device, dtype=dtype), lambda t: t.to(device=device))

    def detach(self) -> Splats:
        return self._map(lambda t: t.detach())

    def clone(self) -> Splats:
        return self._map(lambda t: t.clone())

    def requires_grad_(self, requires_grad: bool = True) -> Splats:
        """Return splats whose five fields are fresh leaves with ``requires_grad`` set; extras stay as they are.

        The tensors are detached copies, so gradients of later computations collect on them
        (``splats.means.grad`` etc.) rather than on whatever produced the originals.
        """
        return self._map(lambda t: t.detach().clone().requires_grad_(requires_grad), lambda t: t)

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
        return self.replace(sh=sh)

    def numpy(self) -> dict[str, np.ndarray]:
        """Detached CPU numpy copies of the five fields (the keywords of :meth:`from_numpy`; not the extras)."""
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

    def _checked_extras(self, extras: Any) -> dict[str, Tensor]:
        if not isinstance(extras, Mapping):
            raise SplatValidationError(f"Splats.extras must be a mapping name -> tensor, got {type(extras).__name__}")
        n = len(self)
        for name, col in extras.items():
            if not is_extras_name(name):
                raise SplatValidationError(
                    f"Splats.extras name {name!r} must be an identifier other than {', '.join(_ALL_FIELDS)}"
                )
            if not isinstance(col, Tensor):
                raise SplatValidationError(f"Splats.extras[{name!r}] must be a torch.Tensor, got {type(col).__name__}")
            if col.ndim == 0 or col.shape[0] != n:
                raise SplatValidationError(
                    f"Splats.extras[{name!r}] has shape {tuple(col.shape)}, expected leading dimension N={n}"
                )
            if col.device != self.device:
                raise SplatValidationError(f"Splats.extras[{name!r}] is on {col.device}, the splats on {self.device}")
        return dict(extras)

    def validate(self) -> Splats:
        """Check shapes and values; raise :class:`SplatValidationError` naming each bad field.

        NaN is never allowed; +-inf is allowed only in ``opacity_logits`` (opacity exactly 1 or 0).
        Quaternions must have non-zero length. Extras values are not checked (NaN may mark a missing
        value there). Returns ``self`` so calls can be chained.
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
        extras = f", extras=[{', '.join(self.extras)}]" if self.extras else ""
        return f"Splats(n={len(self)}, sh_degree={self.sh_degree}, device={self.device}, dtype={self.dtype}{extras})"

    def __eq__(self, other: object) -> bool:
        """Exact equality of the five fields (as ``torch.equal``) and of the extras: names, dtypes and values."""
        if not isinstance(other, Splats):
            return NotImplemented
        return (
            all(torch.equal(getattr(self, f), getattr(other, f)) for f in FIELD_NAMES)
            and self.extras.keys() == other.extras.keys()
            and all(col.dtype == other.extras[name].dtype and torch.equal(col, other.extras[name])
                    for name, col in self.extras.items())
        )

    __hash__ = None  # type: ignore[assignment]

    def __reduce__(self) -> tuple[Any, ...]:
        # The read-only mapping cannot be pickled or deep-copied: rebuild through the constructor instead.
        return _rebuild, (self.tensors(), dict(self.extras))
