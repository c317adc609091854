"""The Gaussians being fitted, with their Adam optimiser, and the row operations densification needs.

Parameters (one Adam parameter group each, as graphdeco / gsplat): ``means`` (N, 3), ``quats`` (N, 4) wxyz,
``log_scales`` (N, 3), ``opacity_logits`` (N,), ``sh_dc`` (N, 1, 3) and ``sh_rest`` (N, K - 1, 3). Rows added
by an operation start with zero Adam moments; the step count is shared (gsplat's convention).
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import Tensor

from ..splats import Splats

NAMES = ("means", "quats", "log_scales", "opacity_logits", "sh_dc", "sh_rest")
ADAM_EPS = 1e-15  # graphdeco / gsplat


class GaussianParameters:
    """Leaf tensors of the Gaussians and one Adam over them (per-parameter learning rates).

    Args:
        tensors: the six parameters (see the module docstring), any float dtype (float32 is used).
        lrs: learning rate of each parameter.
        device: where they live ("cpu" or a CUDA device).
    """

    def __init__(self, tensors: Mapping[str, Tensor], lrs: Mapping[str, float],
                 device: str | torch.device = "cpu") -> None:
        missing = [k for k in NAMES if k not in tensors or k not in lrs]
        if missing:
            raise ValueError(f"missing parameters or learning rates: {', '.join(missing)}")
        self.tensors = {k: tensors[k].detach().to(device=device, dtype=torch.float32).clone().requires_grad_(True)
                        for k in NAMES}
        # fused: one kernel per parameter (on a CPU, 0.03 s instead of 0.05 s a step for 50k SH-3 splats)
        self.optimizer = torch.optim.Adam(
            [{"params": [self.tensors[k]], "lr": float(lrs[k]), "name": k} for k in NAMES], eps=ADAM_EPS,
            fused=True,
        )

    def __len__(self) -> int:
        return self.tensors["means"].shape[0]

    def __getitem__(self, name: str) -> Tensor:
        return self.tensors[name]

    @property
    def sh_degree(self) -> int:
        return int(round((self.tensors["sh_rest"].shape[1] + 1) ** 0.5)) - 1

    def splats(self, sh_degree: int | None = None) -> Splats:
        """The differentiable :class:`Splats` of the current values, with SH bands up to ``sh_degree`` (bands
        above it are left out, so they get no gradient and Adam skips them)."""
        degree = self.sh_degree if sh_degree is None else sh_degree
        rest = self.tensors["sh_rest"][:, : (degree + 1) ** 2 - 1]
        sh = self.tensors["sh_dc"] if degree == 0 else torch.cat([self.tensors["sh_dc"], rest], 1)
        return Splats(means=self.tensors["means"], quats=self.tensors["quats"], log_scales=self.tensors["log_scales"],
                      opacity_logits=self.tensors["opacity_logits"], sh=sh)

    def detached_splats(self) -> Splats:
        """A copy of the current Gaussians (all SH bands), outside autograd."""
        with torch.no_grad():
            return self.splats().detach().clone()

    # ------------------------------------------------------------------ learning rates and steps
    def set_lr(self, name: str, lr: float) -> None:
        for group in self.optimizer.param_groups:
            if group["name"] == name:
                group["lr"] = lr

    def lr(self, name: str) -> float:
        return next(g["lr"] for g in self.optimizer.param_groups if g["name"] == name)

    def zero_grad(self) -> None:
        self.optimizer.zero_grad(set_to_none=True)

    def step(self) -> None:
        self.optimizer.step()

    # ------------------------------------------------------------------ row operations
    def _replace(self, name: str, new: Tensor, moments: dict[str, Tensor] | None) -> None:
        """Swap parameter ``name`` for ``new`` in the optimiser, with the given moments (None: keep)."""
        old = self.tensors[name]
        new = new.detach().requires_grad_(True)
        state = self.optimizer.state.pop(old, None)
        for group in self.optimizer.param_groups:
            if group["name"] == name:
                group["params"] = [new]
        if state is not None:
            if moments is not None:
                state.update(moments)
            self.optimizer.state[new] = state
        self.tensors[name] = new

    def _moments(self, name: str) -> dict[str, Tensor]:
        state = self.optimizer.state.get(self.tensors[name], {})
        return {k: v for k, v in state.items() if k in ("exp_avg", "exp_avg_sq")}

    @torch.no_grad()
    def append(self, rows: Mapping[str, Tensor]) -> None:
        """Add rows (every parameter given, the same count each) with zero Adam moments."""
        for name in NAMES:
            new = rows[name].to(self.tensors[name])
            grown = torch.cat([self.tensors[name].detach(), new])
            moments = {k: torch.cat([v, torch.zeros_like(new)]) for k, v in self._moments(name).items()}
            self._replace(name, grown, moments)

    @torch.no_grad()
    def keep(self, mask: Tensor) -> None:
        """Keep only the rows where ``mask`` (N,) is True, moments included."""
        for name in NAMES:
            moments = {k: v[mask] for k, v in self._moments(name).items()}
            self._replace(name, self.tensors[name].detach()[mask], moments)

    @torch.no_grad()
    def assign(self, rows: Tensor, values: Mapping[str, Tensor], reset: Tensor | None = None) -> None:
        """Overwrite ``rows`` of the given parameters in place, and zero the moments of ``reset`` rows (default:
        ``rows``) in every parameter."""
        for name, value in values.items():
            self.tensors[name][rows] = value.to(self.tensors[name])
        reset = rows if reset is None else reset
        for name in NAMES:
            for v in self._moments(name).values():
                v[reset] = 0

    @torch.no_grad()
    def reset_moments(self, name: str) -> None:
        """Zero both Adam moments of one parameter (all rows)."""
        for v in self._moments(name).values():
            v.zero_()

    # ------------------------------------------------------------------ checkpoints
    def state_tensors(self) -> dict[str, Tensor]:
        """Every tensor needed to continue exactly: the values, both moments and the step count."""
        out = {f"param.{k}": v.detach().cpu().contiguous() for k, v in self.tensors.items()}
        for name in NAMES:
            state = self.optimizer.state.get(self.tensors[name], {})
            for key, value in state.items():
                out[f"adam.{name}.{key}"] = torch.as_tensor(value).detach().cpu().contiguous()
        return out

    def load_state_tensors(self, saved: Mapping[str, Tensor]) -> None:
        device = self.tensors["means"].device
        for name in NAMES:
            self._replace(name, saved[f"param.{name}"].to(device).clone(), None)
            prefix = f"adam.{name}."
            state = {k[len(prefix):]: v.clone() for k, v in saved.items() if k.startswith(prefix)}
            if state:
                # fused Adam keeps its step counter with the values, as the moments
                self.optimizer.state[self.tensors[name]] = {k: v.to(device) for k, v in state.items()}
            else:
                self.optimizer.state.pop(self.tensors[name], None)

    def lrs(self) -> dict[str, float]:
        return {g["name"]: g["lr"] for g in self.optimizer.param_groups}
