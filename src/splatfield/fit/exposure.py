"""Per-photo exposure compensation: an affine colour map per training photo, learnt beside the Gaussians.

Real photos of one capture differ in exposure and white balance (auto exposure, a cloud, a moved light). A
scene fitted to them without compensation must explain those differences with geometry and view-dependent
colour: floaters in front of the brighter photos, SH bands that encode the shutter rather than the material.
Here each training photo ``v`` gets a per-channel gain and offset, and the loss compares

    rgb_v = exp(g_v) * render + b_v          (g_v, b_v: (3,) each)

with the photo. The gains and offsets are centred over the photos (their mean is subtracted before use), so
the map of the *average* photo is the identity and the scene keeps the capture's mean colour: the scene
itself is what is written and evaluated, with no compensation, as graphdeco's and gsplat's appearance
options do when evaluating held-out views.

Convention: colours in [0, 1] linear in the photo's encoding (no gamma change); g in natural-log units.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import Tensor


class ExposureCompensation:
    """Centred per-photo log-gains and offsets, (V, 3) each, with their own Adam.

    Args:
        views: the number of training photos.
        device: where the parameters live.
        lr: Adam's learning rate.
    """

    def __init__(self, views: int, device: str | torch.device = "cpu", lr: float = 2.5e-3) -> None:
        if views < 1:
            raise ValueError(f"exposure compensation needs at least one photo, got {views}")
        self.log_gain = torch.zeros(views, 3, device=device, requires_grad=True)
        self.offset = torch.zeros(views, 3, device=device, requires_grad=True)
        self.optimizer = torch.optim.Adam([self.log_gain, self.offset], lr=lr)

    def gains_and_offsets(self) -> tuple[Tensor, Tensor]:
        """(V, 3) gains and (V, 3) offsets after centring: the mean log-gain and the mean offset are 0."""
        g = self.log_gain - self.log_gain.mean(0, keepdim=True)
        b = self.offset - self.offset.mean(0, keepdim=True)
        return g.exp(), b

    def apply(self, rgb: Tensor, view: int) -> Tensor:
        """(H, W, 3) ``rgb`` as training photo ``view`` (an index into the training photos) would show it."""
        gain, offset = self.gains_and_offsets()
        return rgb * gain[view] + offset[view]

    def step(self) -> None:
        self.optimizer.step()

    def zero_grad(self) -> None:
        self.optimizer.zero_grad(set_to_none=True)

    def state_tensors(self) -> dict[str, Tensor]:
        """Every tensor needed to continue exactly (values and Adam's state)."""
        out = {"log_gain": self.log_gain.detach().cpu().clone(), "offset": self.offset.detach().cpu().clone()}
        for name, p in (("log_gain", self.log_gain), ("offset", self.offset)):
            for key, value in self.optimizer.state.get(p, {}).items():
                out[f"adam.{name}.{key}"] = torch.as_tensor(value).detach().cpu().clone()
        return out

    def load_state_tensors(self, saved: Mapping[str, Tensor]) -> None:
        with torch.no_grad():
            self.log_gain.copy_(saved["log_gain"])
            self.offset.copy_(saved["offset"])
        for name, p in (("log_gain", self.log_gain), ("offset", self.offset)):
            prefix = f"adam.{name}."
            state = {k[len(prefix):]: v.clone().to(p.device) for k, v in saved.items() if k.startswith(prefix)}
            if state:
                self.optimizer.state[p] = state
