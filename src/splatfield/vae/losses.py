"""Losses for the VAEs: Sinkhorn W2 and Chamfer between coloured clouds, KL, parameter-space MSE.

Clouds are (B, P, C) tensors: channels 0..2 are xyz, the rest (rgb, opacity) are "colour". The ground
cost between two points is ``|x_i - y_j|^2 + lam * |c_i - c_j|^2`` (opacity weighted by
``opacity_weight``, default ``lam``).

The Sinkhorn solver is batched and designed for many small problems on a CPU: each epsilon stage
computes one stabilised kernel ``exp((f_i + g_j - C_ij) / eps)`` with the current potentials absorbed
(so it never under/overflows as epsilon shrinks) and then runs cheap scaling iterations that are batched
matrix-vector products, instead of a log-sum-exp over the whole (B, P, P) cost per iteration.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor

_TINY = 1e-30  # floor of kernel row / column sums: keeps a fully underflowed row finite
_MIN_EXPONENT = -60.0
_KEEP = math.exp(_MIN_EXPONENT - 0.5)  # kernel entries at or below this are zeroed
MATCHINGS = ("joint", "position", "direction")
# e^-7 of the largest axis: thin enough to keep the faces of the flattest training splats (e^-8) apart
# (their thin coordinates, float32 mixtures of O(1) world coordinates, resolve to ~1e-7).
WHITENING_FLOOR = 1e-3


def weighted_features(cloud: Tensor, lam: float, opacity_weight: float | None = None) -> Tensor:
    """Scale a cloud's channels so plain squared distance equals the ground cost.

    Args:
        cloud: (B, P, C) with xyz in channels 0..2, rgb in 3..5 and (if C == 7) opacity in 6.

    Returns:
        (B, P, C) features: xyz unchanged, colour times sqrt(lam), opacity times sqrt(opacity_weight).
    """
    ow = lam if opacity_weight is None else opacity_weight
    w = torch.ones(cloud.shape[-1], dtype=cloud.dtype, device=cloud.device)
    w[3:6] = math.sqrt(lam)
    w[6:] = math.sqrt(ow)
    return cloud * w


def cost_matrix(x: Tensor, y: Tensor, lam: float = 1.0, opacity_weight: float | None = None) -> Tensor:
    """Ground cost between every pair of points of two batches of clouds.

    Args:
        x: (B, P, C), y: (B, Q, C) clouds.

    Returns:
        (B, P, Q) ``|x_i - y_j|^2 + lam |c_i - c_j|^2`` (clamped at 0 against rounding).
    """
    fx = weighted_features(x, lam, opacity_weight)
    fy = weighted_features(y, lam, opacity_weight)
    # |a|^2 + |b|^2 - 2 a.b as one batched GEMM: far cheaper than materialising (B, P, Q, C) differences.
    sq = torch.baddbmm((fx * fx).sum(-1, keepdim=True), fx, fy.transpose(1, 2), alpha=-2.0)
    return (sq + (fy * fy).sum(-1).unsqueeze(1)).clamp_min(0.0)


def whitening(cloud: Tensor, floor: float = WHITENING_FLOOR) -> Tensor:
    """The map ``(M + floor^2 I)^(-1/2)`` that turns an ellipsoid cloud into (about) its directions.

    ``M = 3 mean_j y_j y_j^T`` is the shape matrix of the cloud (the covariance, in the normalised frame,
    of the Gaussian it was sampled from): mapped by it the ellipsoid becomes a unit sphere and each point
    its sampling direction. ``floor`` (relative to the largest axis) keeps degenerate axes finite.

    Args:
        cloud: (B, Q, C) clouds, xyz in channels 0..2.

    Returns:
        (B, 3, 3) symmetric float64 maps (no gradient).
    """
    with torch.no_grad():
        y = cloud[..., :3].double()
        evals, evecs = torch.linalg.eigh(3.0 * y.transpose(1, 2) @ y / y.shape[1])
        inv_sqrt = (evals.clamp_min(0.0) + floor * floor).rsqrt()
        return (evecs * inv_sqrt.unsqueeze(1)) @ evecs.transpose(1, 2)


def chamfer(x: Tensor, y: Tensor, lam: float = 1.0, opacity_weight: float | None = None,
            matching: str = "joint") -> Tensor:
    """Squared Chamfer distance between coloured clouds, both directions.

    Args:
        x: (B, P, C), y: (B, Q, C).
        lam, opacity_weight: colour / opacity weights of the cost.
        matching: how each point finds its partner in the other cloud. ``"joint"``: the nearest under the
            full cost ``|dx|^2 + lam |dc|^2``. ``"position"``: the nearest in xyz, then the full cost of that
            pair, i.e. geometry Chamfer plus the colour error at the matched surface point. With
            ``"joint"`` and a large ``lam`` a target point may pick a distant predicted point of better
            colour, which bends the geometry gradients; ``"position"`` keeps geometry and colour decoupled.
            ``"direction"``: as ``"position"``, but nearest after each cloud's xyz is mapped by the whitening
            of its own ellipsoid (:func:`whitening`), i.e. nearest in the direction the colour belongs to.
            On a flat splat the points of its two faces are close in xyz but carry the colours of opposite
            directions: position matching pairs them at random as soon as the prediction is off by more
            than the thickness, which washes the view-dependent colour out; direction matching pairs each
            face with its own, even when the predicted splat is tilted or too thick. The cost is still
            the unwhitened one. Meant for decoders whose clouds are ellipsoids (``geometry="affine"``).

    Returns:
        (B,) ``mean_i C_i,m(i) + mean_j C_m(j),j``; zero for identical clouds, symmetric in x, y.
    """
    if matching == "joint":
        c = cost_matrix(x, y, lam, opacity_weight)
        return c.amin(2).mean(1) + c.amin(1).mean(1)
    if matching not in MATCHINGS:
        raise ValueError(f"matching must be one of {', '.join(MATCHINGS)}, got {matching!r}")
    with torch.no_grad():
        if matching == "direction":
            d = torch.cdist(x[..., :3].double() @ whitening(x), y[..., :3].double() @ whitening(y))
        else:
            d = torch.cdist(x[..., :3], y[..., :3])
        to_y, to_x = d.argmin(2), d.argmin(1)  # (B, P) into y, (B, Q) into x
    fx = weighted_features(x, lam, opacity_weight)
    fy = weighted_features(y, lam, opacity_weight)
    gather = lambda f, idx: torch.gather(f, 1, idx.unsqueeze(-1).expand(-1, -1, f.shape[-1]))  # noqa: E731
    return (fx - gather(fy, to_y)).pow(2).sum(-1).mean(1) + (fy - gather(fx, to_x)).pow(2).sum(-1).mean(1)


def epsilon_schedule(diameter2: float, blur: float, scaling: float) -> list[float]:
    """Geometric epsilon schedule from ``diameter2`` (max cost) down to ``blur^2``.

    Each stage multiplies epsilon by ``scaling^2`` (``scaling`` in (0, 1)); the last value is ``blur^2``.
    """
    if not 0.0 < scaling < 1.0:
        raise ValueError(f"scaling must be in (0, 1), got {scaling}")
    target = blur * blur
    eps = [max(diameter2, target)]
    while eps[-1] > target:
        eps.append(max(eps[-1] * scaling * scaling, target))
    return eps


def _sinkhorn_plan(c: Tensor, eps_list: list[float], iters_per_stage: int, final_iters: int
                   ) -> tuple[Tensor, Tensor, Tensor]:
    """Entropic OT between uniform measures for a batch of cost matrices.

    Args:
        c: (B, P, Q) costs.

    Returns:
        plan (B, P, Q) (sums to 1 per batch), dual potentials f (B, P) and g (B, Q) at the final
        epsilon, with plan_ij ~= exp((f_i + g_j - c_ij) / eps) / (P Q).
    """
    b, p, q = c.shape
    f = c.new_zeros(b, p)
    g = c.new_zeros(b, q)
    for stage, eps in enumerate(eps_list):
        e = f.unsqueeze(2) + g.unsqueeze(1)
        # Shift each row's maximum to 0 (absorbed into f): no row of the kernel can underflow entirely.
        # Weights under e^-60 (relative to the row's largest) are set to exactly 0: left to underflow they
        # become subnormal floats, which make exp and the products below ~50x slower on x86. (Flooring
        # them instead would flatten columns whose every entry is below the floor and bias the plan.)
        if c.requires_grad:  # unrolled autograd: no in-place ops
            e = (e - c) / eps
            rowmax = e.amax(2, keepdim=True)
            k = torch.nn.functional.threshold(torch.exp((e - rowmax).clamp_min(_MIN_EXPONENT - 1)), _KEEP, 0.0)
        else:  # in place: the kernel is the only (B, P, Q) temporary per stage
            e = e.sub_(c).mul_(1.0 / eps)
            rowmax = e.amax(2, keepdim=True)
            k = torch.threshold_(e.sub_(rowmax).clamp_min_(_MIN_EXPONENT - 1).exp_(), _KEEP, 0.0)  # in {0} U [e^-60, 1]
        f = f - eps * rowmax.squeeze(2)
        n_it = final_iters if stage == len(eps_list) - 1 else iters_per_stage
        v = c.new_ones(b, q, 1)
        for _ in range(n_it):
            # uniform weights: u_i = 1 / mean_j(K_ij v_j), v_j = 1 / mean_i(K_ij u_i)
            u = q / torch.bmm(k, v).clamp_min(_TINY)
            v = p / torch.bmm(k.transpose(1, 2), u).clamp_min(_TINY)
        f = f + eps * torch.log(u.squeeze(2))
        g = g + eps * torch.log(v.squeeze(2))
    plan = k * (u / (p * q)) * v.transpose(1, 2)
    return plan, f, g


def sinkhorn_w2(
    x: Tensor,
    y: Tensor,
    lam: float = 1.0,
    opacity_weight: float | None = None,
    blur: float = 0.02,
    scaling: float = 0.5,
    iters_per_stage: int = 2,
    final_iters: int = 10,
    debias: bool = True,
    backprop: str = "envelope",
    chunk: int = 8,
) -> Tensor:
    """Squared Wasserstein-2 distance between batches of uniformly weighted coloured clouds (Sinkhorn).

    Args:
        x: (B, P, C), y: (B, Q, C).
        lam, opacity_weight: colour / opacity weights of the ground cost.
        blur: final entropic blur; epsilon ends at ``blur^2`` (in units of the ground cost).
        scaling: epsilon shrinks by ``scaling^2`` per stage, starting at the largest cost in the batch.
        iters_per_stage, final_iters: scaling iterations per intermediate stage and at the final epsilon.
        debias: return the Sinkhorn divergence ``OT_eps(x,y) - (OT_eps(x,x) + OT_eps(y,y)) / 2`` (dual
            values; zero for identical clouds; 3x the work). Without it the value is the transport cost
            of the entropic plan, which is biased upwards where the clouds are closer than the blur
            (e.g. +50% at W2^2 ~ 0.01 with blur 0.05): use ``debias=False`` only with a small blur and
            many iterations (evaluation), the default for training.
        backprop: ``"envelope"``: the iterations run without autograd and the gradient is that of the
            cost under the fixed final plan (exact for the entropic problem at convergence);
            ``"unroll"``: autograd through every iteration (more memory and time).
        chunk: pairs solved together in envelope mode (small: the kernels stay in cache).

    Returns:
        (B,) values. With the defaults they are within about 1% (mean) of the exact squared W2 of
        ellipsoid clouds of 144 points; without ``debias``, ``<plan, C>`` approaches it as ``blur`` -> 0.
    """
    if backprop not in ("envelope", "unroll"):
        raise ValueError(f"backprop must be 'envelope' or 'unroll', got {backprop!r}")
    c = cost_matrix(x, y, lam, opacity_weight)
    eps_list = epsilon_schedule(float(c.detach().amax()), blur, scaling)

    def solve(cost: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        if backprop == "unroll":
            return _sinkhorn_plan(cost, eps_list, iters_per_stage, final_iters)
        # Small batch chunks keep each kernel (chunk * P * Q floats) in cache across the iterations,
        # which are memory-bound matrix-vector products.
        with torch.no_grad():
            parts = [_sinkhorn_plan(part, eps_list, iters_per_stage, final_iters)
                     for part in cost.detach().split(chunk)]
        return tuple(torch.cat(t) for t in zip(*parts, strict=True))  # type: ignore[return-value]

    if not debias:
        plan, _, _ = solve(c)
        return (plan * c).sum((1, 2))

    def ot_eps(cost: Tensor) -> Tensor:
        # Entropic OT value <a, f> + <b, g>; its gradient in the cost is the plan (envelope theorem).
        plan, f, g = solve(cost)
        if backprop == "unroll":
            return f.mean(1) + g.mean(1)
        surrogate = (plan * cost).sum((1, 2))
        return (f.mean(1) + g.mean(1)) + surrogate - surrogate.detach()

    cxx = cost_matrix(x, x, lam, opacity_weight)
    cyy = cost_matrix(y, y, lam, opacity_weight)
    return ot_eps(c) - 0.5 * (ot_eps(cxx) + ot_eps(cyy))


def kl_divergence(mu: Tensor, logvar: Tensor) -> Tensor:
    """KL(N(mu, diag exp(logvar)) || N(0, I)) per sample.

    Args:
        mu, logvar: (B, D).

    Returns:
        (B,) ``0.5 * sum_d (mu^2 + exp(logvar) - 1 - logvar)``.
    """
    return 0.5 * (mu * mu + logvar.exp() - 1.0 - logvar).sum(-1)


def view_colour_mse(pred_sh: Tensor, target_sh: Tensor) -> Tensor:
    """Mean over the sphere of the squared error of the view-dependent colour (SH bands >= 1), per sample.

    Args:
        pred_sh, target_sh: (B, K, 3) SH coefficients (K >= 1; the band-0 term is ignored).

    Returns:
        (B,) ``sum_{k >= 1, c} (pred - target)^2 / (4 pi)``: by the orthonormality of the real SH basis this
        is ``mean over directions d of |f_pred(d) - f_target(d)|^2`` for the colour f minus its DC part.
    """
    return (pred_sh[:, 1:] - target_sh[:, 1:]).pow(2).sum((1, 2)) / (4 * math.pi)


def theta_mse(pred: Tensor, target: Tensor) -> Tensor:
    """Mean squared error per sample between parameter representations (B, F) -> (B,)."""
    return ((pred - target) ** 2).mean(-1)


@dataclass(frozen=True)
class ReconLoss:
    """A named per-pair reconstruction loss ``(pred, target) -> (B,)`` with its settings.

    ``space`` says what it compares: ``"field"`` (coloured clouds (B, P, 7)) or ``"theta"`` (ParamVAE
    representations (B, F)).
    """

    name: str
    space: str
    fn: Callable[[Tensor, Tensor], Tensor]
    params: dict

    def __call__(self, pred: Tensor, target: Tensor) -> Tensor:
        return self.fn(pred, target)

    @property
    def config(self) -> dict:
        return {"name": self.name, **self.params}


def make_loss(name: str, **kw: float | int | bool | str | None) -> ReconLoss:
    """Select a reconstruction loss by name.

    Names: ``"w2"`` / ``"sinkhorn"`` (kwargs of :func:`sinkhorn_w2`), ``"chamfer"`` (``lam``,
    ``opacity_weight``, ``matching``), ``"theta_mse"`` (none).
    """
    if name in ("w2", "sinkhorn"):
        def fn(a: Tensor, b: Tensor) -> Tensor:
            return sinkhorn_w2(a, b, **kw)  # type: ignore[arg-type]
        return ReconLoss("w2", "field", fn, dict(kw))
    if name == "chamfer":
        def fn(a: Tensor, b: Tensor) -> Tensor:
            return chamfer(a, b, **kw)  # type: ignore[arg-type]
        return ReconLoss("chamfer", "field", fn, dict(kw))
    if name == "theta_mse":
        if kw:
            raise ValueError(f"theta_mse takes no options, got {sorted(kw)}")
        return ReconLoss("theta_mse", "theta", theta_mse, {})
    raise ValueError(f"unknown loss {name!r}; choose from 'w2' (alias 'sinkhorn'), 'chamfer', 'theta_mse'")
