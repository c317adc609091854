"""The latent space of the Gaussian embeddings, measured: noise robustness, interpolation, clustering,
uniqueness and generation (docs/LATENT.md has the definitions, choices and numbers).

Every study takes codecs by name (``{"sfvae": codec, "param": codec}``) and returns plain dicts, so the
CLI (``splatfield vae robustness / interpolate / cluster / uniqueness / sample``) and
``benchmarks/latent_report.py`` are thin layers over this module. Raw theta (the Gaussian's parameters
as stored) is measured beside the latents wherever it makes sense.

Definitions in brief:

* Robustness: scene PSNR against the original render after adding N(0, (sigma * std_d)^2) to latent dim d
  of every Gaussian, std_d the spread of dim d over the scene's latents; encode once, decode per sigma.
* Interpolation: ``method="latent"`` lerps z (and centre, log_size) and decodes; ``"theta"`` lerps means,
  log-scales, opacity logits and SH and slerps quaternions along the shorter arc; ``"theta_linear"`` lerps
  the raw quaternion components too (the naive interpolation the paper says jitters).
* Smoothness of a morph g_0..g_T: max_t W2(g_t, g_t+1) / mean_t W2(g_t, g_t+1) (1.0: perfectly even steps),
  W2 the exact Wasserstein-2 distance between the fields (``field.sample``) of consecutive Gaussians, by
  default in the normalised frame (shape, orientation, colour, opacity), colour and opacity in the ground
  cost with weight ``lam``.
* Clustering: k-means (k-means++ init) on standardised features, optionally with position
  (:func:`splatfield.segment.cluster.cluster_labels`); adjusted Rand index against known groups.
* Uniqueness: distance between the embeddings of a Gaussian and of re-parameterisations of it (same
  covariance, same colour), relative to the median distance between different Gaussians.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence

import numpy as np
import torch
from torch import Tensor

from ..camera import Camera
from ..edit import scale, translate
from ..errors import SplatfieldError
from ..geometry import quat_to_rotmat, rotmat_to_quat, slerp
from ..segment import adjusted_rand_index
from ..segment.cluster import LOGIT_CLAMP, cluster_labels, theta_features
from ..splats import Splats
from .codec import Latents, VAECodec

# (stage, done, total): progress of a long study, e.g. ("decode sfvae sigma=0.1", 40000, 152746)
StageProgress = Callable[[str, int, int], None]

DEFAULT_SIGMAS = (0.0, 0.05, 0.1, 0.2, 0.3, 0.5)
THETA_METHODS = ("theta", "theta_linear")
PSNR_CAP_DB = 100.0  # as splatfield.compare: identical renders would give +inf


class LatentSpaceError(SplatfieldError, ValueError):
    """Bad input to a latent-space study (scenes of unequal count, unknown method, missing codec, ...)."""


# ============================================================================================ robustness
def latent_spread(z: Tensor) -> Tensor:
    """(N, D) latents -> (D,) population standard deviation of each dimension over the N Gaussians."""
    if z.shape[0] < 2:
        return torch.zeros(z.shape[1], dtype=z.dtype)
    return z.std(0, unbiased=False)


def perturb(latents: Latents, sigma: float, noise: Tensor) -> Latents:
    """Latents with ``sigma * spread_d * noise[:, d]`` added to dim d (``noise`` (N, D) standard normal).

    The noise is relative to each dimension's spread over these latents (:func:`latent_spread`), so sigma
    means the same thing for models whose latent dimensions have different scales.
    """
    if noise.shape != latents.z.shape:
        raise LatentSpaceError(f"noise has shape {tuple(noise.shape)}, latents {tuple(latents.z.shape)}")
    z = latents.z + sigma * latent_spread(latents.z)[None, :] * noise
    return Latents(latents.centers, latents.log_size, z, latents.sh_degree, latents.model_id)


def _render_views(splats: Splats, cameras: Sequence[Camera], background: Sequence[float]) -> list[Tensor]:
    from ..render import render

    with torch.no_grad():
        return [render(splats, cam, background=background).rgb.clamp(0, 1) for cam in cameras]


def _mean_psnr(images: Sequence[Tensor], refs: Sequence[Tensor]) -> float:
    from ..metrics import psnr

    values = [min(float(psnr(img, ref)), PSNR_CAP_DB) for img, ref in zip(images, refs, strict=True)]
    return sum(values) / len(values)


def robustness(
    codecs: Mapping[str, VAECodec],
    splats: Splats,
    cameras: Sequence[Camera],
    sigmas: Sequence[float] = DEFAULT_SIGMAS,
    seed: int = 0,
    background: Sequence[float] = (0.0, 0.0, 0.0),
    progress: StageProgress | None = None,
) -> dict:
    """Scene PSNR (vs the original's renders) after relative Gaussian noise on every latent, per model.

    Each scene is encoded once per model; one standard-normal noise draw (N, D) from ``seed`` is scaled by
    each sigma, so the curves differ only in the noise size (sigma = 0 is the plain reconstruction).

    Returns:
        ``{"sigmas": [...], <name>: [psnr per sigma], "seconds": {<name>: {"encode", "decode", "render"}},
        "count", "views", "width", "height", "seed"}``; ``decode`` / ``render`` are per-sigma lists.
    """
    if not cameras:
        raise LatentSpaceError("robustness needs at least one camera")
    if not codecs:
        raise LatentSpaceError("robustness needs at least one codec")
    refs = _render_views(splats, cameras, background)
    out: dict = {"sigmas": [float(s) for s in sigmas], "seconds": {}, "count": len(splats), "views": len(cameras),
                 "width": cameras[0].width, "height": cameras[0].height, "seed": seed}
    for name, codec in codecs.items():
        def stage(label: str):
            return None if progress is None else (lambda done, total: progress(label, done, total))

        t0 = time.perf_counter()
        latents = codec.encode(splats, progress=stage(f"encode {name}"))
        timing = {"encode": time.perf_counter() - t0, "decode": [], "render": []}
        noise = torch.randn(latents.z.shape, generator=torch.Generator().manual_seed(seed))
        psnrs = []
        for sigma in sigmas:
            t0 = time.perf_counter()
            decoded = codec.decode(perturb(latents, float(sigma), noise), progress=stage(f"decode {name} {sigma:g}"))
            timing["decode"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            psnrs.append(_mean_psnr(_render_views(decoded, cameras, background), refs))
            timing["render"].append(time.perf_counter() - t0)
        out[name] = psnrs
        out["seconds"][name] = timing
    return out


# ============================================================================================ interpolation
def _check_pair(a: Splats, b: Splats) -> None:
    if not isinstance(a, Splats) or not isinstance(b, Splats):
        raise LatentSpaceError("interpolate needs two Splats")
    if len(a) != len(b):
        raise LatentSpaceError(f"interpolate needs splat sets of equal count (Gaussian i of A morphs into "
                               f"Gaussian i of B); got {len(a)} and {len(b)}")


def _lerp(a: Tensor, b: Tensor, t: float) -> Tensor:
    # (1 - t) a + t b rather than a + t (b - a): exact at both ends for finite inputs
    return a * (1 - t) + b * t


def _theta_frame(a: Splats, b: Splats, t: float, method: str) -> Splats:
    if method == "theta":
        quats = slerp(a.quats, b.quats, t)
    else:
        quats = _lerp(a.quats, b.quats, t)
        # exactly opposite quaternions meet at 0 half-way; keep the splats valid there (a measure-zero case)
        quats = torch.where(quats.norm(dim=-1, keepdim=True) < 1e-12, a.quats, quats)
    return Splats(
        means=_lerp(a.means, b.means, t), quats=quats, log_scales=_lerp(a.log_scales, b.log_scales, t),
        opacity_logits=_lerp(a.opacity_logits.clamp(-LOGIT_CLAMP, LOGIT_CLAMP),
                             b.opacity_logits.clamp(-LOGIT_CLAMP, LOGIT_CLAMP), t),
        sh=_lerp(a.sh, b.sh, t),
    )


def interpolate(
    a: Splats,
    b: Splats,
    steps: int,
    method: str = "latent",
    codec: VAECodec | None = None,
) -> list[Splats]:
    """Morph Gaussian i of ``a`` into Gaussian i of ``b`` for every i, in ``steps`` frames (ends included).

    Args:
        a, b: N Gaussians each (single Gaussians: N = 1; whole scenes of equal count).
        steps: number of frames T >= 2, at t = k / (T - 1).
        method: "latent" (lerp of z, centre and log_size, then ``codec.decode``; frame 0 is
            decode(encode(a))); "theta" (lerp of means, log-scales, opacity logits and SH, slerp of the
            quaternions along the shorter arc); "theta_linear" (as "theta" but the raw quaternion components
            are lerped too). Theta frames 0 and T-1 are ``a`` and ``b`` themselves; in between, opacity logits
            of +-inf are taken as +-20.
        codec: needed for "latent".

    Returns:
        T Splats of N Gaussians each; SH degree of ``b``'s if they differ (theta) or the codec's (latent).
    """
    _check_pair(a, b)
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 2:
        raise LatentSpaceError(f"steps must be an int >= 2 (the two ends included), got {steps!r}")
    ts = [k / (steps - 1) for k in range(steps)]
    if method == "latent":
        if codec is None:
            raise LatentSpaceError("method='latent' needs a codec (vae.load(...))")
        la, lb = codec.encode(a), codec.encode(b)
        lats = [Latents(_lerp(la.centers, lb.centers, t), _lerp(la.log_size, lb.log_size, t), _lerp(la.z, lb.z, t),
                        la.sh_degree, la.model_id) for t in ts]
        # one decode call for all frames (cheaper than T calls for small N)
        cat = Latents(*(torch.cat([getattr(x, f) for x in lats]) for f in ("centers", "log_size", "z")),
                      la.sh_degree, la.model_id)
        decoded = codec.decode(cat)
        n = len(a)
        return [decoded[k * n:(k + 1) * n] for k in range(steps)]
    if method not in THETA_METHODS:
        raise LatentSpaceError(f"unknown interpolation method {method!r}; choose latent, theta or theta_linear")
    degree = max(a.sh_degree, b.sh_degree)
    a, b = a.with_sh_degree(degree), b.with_sh_degree(degree)
    return [a.clone()] + [_theta_frame(a, b, t, method) for t in ts[1:-1]] + [b.clone()]


FRAMES = ("normalised", "common")


def _frame_clouds(frames: Sequence[Splats], n_points: int, frame: str = "normalised") -> Tensor:
    """(T, N, P, 7) field clouds (xyz, rgb, opacity) of every frame.

    ``frame="normalised"``: each frame's cloud as the SF-VAE sees it, centre and size normalised out
    (``field.sample``'s points), so distances measure shape, orientation, colour and opacity only. Size and
    position move log-linearly / linearly in every method, and in a common frame an exponential size change
    (log-scales lerped from -8 to 0 grow the Gaussian e-fold per step) would dominate every step distance.
    ``frame="common"``: one frame per Gaussian index over the morph: origin at the mean of its centres,
    unit its largest field size, so size and position changes count too.
    """
    from ..field import sample

    if frame not in FRAMES:
        raise LatentSpaceError(f"unknown frame {frame!r}; choose {' or '.join(FRAMES)}")
    fields = [sample(f, n_points=n_points) for f in frames]
    if frame == "normalised":
        return torch.stack([f.cloud() for f in fields])
    centers = torch.stack([f.centers for f in fields])                        # (T, N, 3)
    sizes = torch.stack([f.log_size for f in fields]).exp()                   # (T, N)
    origin = centers.mean(0)
    unit = sizes.amax(0)
    clouds = []
    for f, c, s in zip(fields, centers, sizes, strict=True):
        pts = (f.points * s[:, None, None] + (c - origin)[:, None, :]) / unit[:, None, None]
        clouds.append(torch.cat([pts, f.colors, f.opacity[..., None]], -1))
    return torch.stack(clouds)


def exact_w2(x: Tensor, y: Tensor, lam: float = 1.0) -> Tensor:
    """Exact W2 (not squared) between pairs of uniform clouds of equal size, by optimal assignment.

    Args:
        x, y: (B, P, 7) clouds (xyz, rgb, opacity); ground cost |dx|^2 + lam (|d rgb|^2 + |d opacity|^2).

    Returns:
        (B,) float64 distances. For uniform measures on P points each the optimal plan is a permutation, so
        ``scipy.optimize.linear_sum_assignment`` solves it exactly (no entropic bias at small distances).
    """
    from scipy.optimize import linear_sum_assignment

    x, y = x.double(), y.double()
    exact = "donot_use_mm_for_euclid_dist"  # the matmul shortcut leaves ~1e-8 rounding on identical points
    cost = (torch.cdist(x[..., :3], y[..., :3], compute_mode=exact) ** 2
            + lam * torch.cdist(x[..., 3:], y[..., 3:], compute_mode=exact) ** 2)
    out = torch.empty(len(x), dtype=torch.float64)
    for i, c in enumerate(cost.numpy()):
        rows, cols = linear_sum_assignment(c)
        out[i] = math.sqrt(max(float(c[rows, cols].mean()), 0.0))
    return out


def step_distances(frames: Sequence[Splats], n_points: int = 96, lam: float = 1.0,
                   frame: str = "normalised") -> Tensor:
    """(N, T-1) W2 between the fields of consecutive frames of each morph (``frame``: see :func:`_frame_clouds`)."""
    clouds = _frame_clouds(frames, n_points, frame)                                # (T, N, P, 7)
    t, n, p, c = clouds.shape
    a = clouds[:-1].reshape(-1, p, c)
    b = clouds[1:].reshape(-1, p, c)
    return exact_w2(a, b, lam).reshape(t - 1, n).T


def smoothness(frames: Sequence[Splats], n_points: int = 96, lam: float = 1.0, frame: str = "normalised") -> Tensor:
    """(N,) max step / mean step of each morph's field W2 (1.0: perfectly even); NaN where nothing moves."""
    d = step_distances(frames, n_points, lam, frame)
    mean = d.mean(1)
    return torch.where(mean > 1e-12, d.amax(1) / mean.clamp_min(1e-300), torch.full_like(mean, float("nan")))


def random_pairs(splats: Splats, n: int, seed: int = 0, centred: bool = True) -> tuple[Splats, Splats]:
    """``n`` random pairs of distinct Gaussians of ``splats`` (two Splats of n each).

    ``centred`` moves every Gaussian to the origin: translation is linear in every method, so it would
    only add the same amount to each step and dilute the differences in shape, orientation and colour.
    """
    if len(splats) < 2:
        raise LatentSpaceError("random_pairs needs at least two Gaussians")
    g = torch.Generator().manual_seed(seed)
    i = torch.randint(len(splats), (n,), generator=g)
    j = (i + torch.randint(1, len(splats), (n,), generator=g)) % len(splats)  # j != i
    a, b = splats[i], splats[j]
    if centred:
        a, b = a.replace(means=torch.zeros_like(a.means)), b.replace(means=torch.zeros_like(b.means))
    return a, b


def _summary(values: Tensor) -> dict:
    v = values[torch.isfinite(values)].double()
    if len(v) == 0:
        return {"median": float("nan"), "mean": float("nan"), "p90": float("nan"), "max": float("nan"), "count": 0}
    return {"median": float(v.median()), "mean": float(v.mean()), "p90": float(torch.quantile(v, 0.9)),
            "max": float(v.max()), "count": len(v)}


def interpolation_study(
    a: Splats,
    b: Splats,
    codecs: Mapping[str, VAECodec],
    steps: int = 9,
    n_points: int = 96,
    lam: float = 1.0,
    methods: Sequence[str] = THETA_METHODS,
    frame: str = "normalised",
) -> dict:
    """Smoothness of the morphs a[i] -> b[i] for each codec's latent space and each theta method.

    Returns:
        ``{"steps", "pairs", "lam", "frame", "smoothness": {<name>: {median, mean, p90, max, count}},
        "per_pair": {<name>: [...]}, "frames": {<name>: list[Splats]}}`` (``frames`` for strips).
    """
    out: dict = {"steps": steps, "pairs": len(a), "lam": lam, "frame": frame, "smoothness": {}, "per_pair": {},
                 "frames": {}}
    runs = [(name, "latent", codec) for name, codec in codecs.items()] + [(m, m, None) for m in methods]
    for name, method, codec in runs:
        frames = interpolate(a, b, steps, method, codec)
        s = smoothness(frames, n_points, lam, frame)
        out["smoothness"][name] = _summary(s)
        out["per_pair"][name] = [float(v) for v in s]
        out["frames"][name] = frames
    return out


def _extent(frames: Sequence[Splats]) -> tuple[Tensor, Tensor]:
    """(3,) lower and upper corners of the 3-sigma boxes of every Gaussian of every frame (float64)."""
    means = torch.cat([f.means for f in frames]).double()
    reach = torch.cat([f.log_scales.amax(-1) for f in frames]).double().clamp(max=30).exp() * 3
    return (means - reach[:, None]).amin(0), (means + reach[:, None]).amax(0)


def framing_camera(frames: Sequence[Splats], width: int = 96, height: int = 96) -> Camera:
    """A camera looking down +z at every Gaussian of every frame, their 3-sigma extents in view.

    The renderer culls splats nearer than z = 0.2, so frames much smaller than 1 need :func:`unit_frame`
    first (as :func:`morph_strip` does).
    """
    lo, hi = _extent(frames)
    target = ((lo + hi) / 2).numpy()
    radius = float((hi - lo)[:2].amax()) / 2 + 1e-9
    dist = 1.15 * radius / math.tan(math.radians(25.0)) + float(hi[2] - lo[2]) / 2
    return Camera.look_at(target - np.array([0.0, 0.0, dist]), target, (0.0, -1.0, 0.0), width, height, 50.0)


def unit_frame(frames: Sequence[Splats]) -> list[Splats]:
    """The frames translated and scaled together (means and scales: the same look) to a unit-radius box at 0."""
    lo, hi = _extent(frames)
    centre = ((lo + hi) / 2).float()
    factor = 2.0 / max(float((hi - lo).amax()), 1e-30)
    return [scale(translate(f, -centre.to(f.dtype)), factor) for f in frames]


def morph_strip(
    frames_by_method: Mapping[str, Sequence[Splats]],
    camera: Camera | None = None,
    index: int | None = 0,
    tile: int = 96,
    background: Sequence[float] = (0.08, 0.08, 0.08),
) -> np.ndarray:
    """One row per method, one column per frame: renders of Gaussian ``index`` (None: whole frames).

    Without ``camera``, every frame of every method is brought into one unit frame (:func:`unit_frame`) and
    seen by one :func:`framing_camera`, so rows are comparable and tiny Gaussians are not culled by the
    near plane. Returns (H, W, 3) uint8.
    """
    from ..imageio import contact_sheet

    names = list(frames_by_method)
    counts = [len(frames_by_method[n]) for n in names]
    flat = [f if index is None else f[index] for n in names for f in frames_by_method[n]]
    if camera is None:
        flat = unit_frame(flat)
        camera = framing_camera(flat, tile, tile)
    images, labels = [], []
    k = 0
    for name, count in zip(names, counts, strict=True):
        for j in range(count):
            images.extend(_render_views(flat[k], [camera], background))
            labels.append(name if j == 0 else "")
            k += 1
    return contact_sheet(images, labels, columns=counts[0], max_tile_width=camera.width)


# ============================================================================================ clustering
def cluster_study(
    splats: Splats,
    truth: Tensor,
    codecs: Mapping[str, VAECodec],
    k: int | None = None,
    seed: int = 0,
    position_weight: float = 1.0,
) -> dict:
    """k-means clusters of SF / baseline latents and raw theta against known groups, with and without position.

    Raw theta uses the SH truncated to the highest degree the codecs see (the same colour information).

    Returns:
        ``{"k", "position_weight", "ari": {<name>: {"features": ARI, "features+position": ARI}},
        "labels": {<name>: {"features": (N,), "features+position": (N,)}}}``; names are the codecs' and "theta".
    """
    truth = torch.as_tensor(truth)
    k = int(k or len(torch.unique(truth)))
    degree = min(splats.sh_degree, max((c.sh_degree for c in codecs.values()), default=splats.sh_degree))
    feats = {name: codec.encode(splats).z for name, codec in codecs.items()}
    feats["theta"] = theta_features(splats.with_sh_degree(degree))
    out: dict = {"k": k, "position_weight": position_weight, "ari": {}, "labels": {}}
    for name, f in feats.items():
        out["ari"][name], out["labels"][name] = {}, {}
        for key, pos in (("features", None), ("features+position", splats.means)):
            labels = cluster_labels(f, k, seed, pos, position_weight)
            out["ari"][name][key] = adjusted_rand_index(labels, truth)
            out["labels"][name][key] = labels
    return out


# ============================================================================================ uniqueness
def reparameterisations(splats: Splats) -> dict[str, Splats]:
    """Other parameter vectors of the same Gaussians: same mean, covariance, opacity and (world-frame) SH.

    * ``negate_quat``: q -> -q (the same rotation);
    * ``cycle_axes``: local axes and their scales permuted cyclically (0, 1, 2) -> (1, 2, 0) (det stays +1);
    * ``swap_axes``: axes 0 and 1 swapped with their scales, axis 2 negated (keeps det +1);
    * ``flip_axes``: axes 0 and 1 negated (a half turn about local axis 2);
    * ``combined``: cycle, flip and negate together.

    The SH are in the world frame, so they never change. Quaternions come back unit length.
    """
    rot = quat_to_rotmat(splats.quats)
    ls = splats.log_scales

    def make(r: Tensor, log_scales: Tensor, negate: bool = False) -> Splats:
        q = rotmat_to_quat(r).to(splats.dtype)
        return splats.replace(quats=-q if negate else q, log_scales=log_scales)

    cyc = [1, 2, 0]
    cycled = rot[..., cyc]
    swapped = torch.stack([rot[..., 1], rot[..., 0], -rot[..., 2]], -1)
    flip = torch.tensor([-1.0, -1.0, 1.0], dtype=rot.dtype)
    return {
        "negate_quat": splats.replace(quats=-splats.unit_quats),
        "cycle_axes": make(cycled, ls[:, cyc]),
        "swap_axes": make(swapped, ls[:, [1, 0, 2]]),
        "flip_axes": make(rot * flip, ls),
        "combined": make(cycled * flip, ls[:, cyc], negate=True),
    }


def uniqueness(
    codecs: Mapping[str, VAECodec],
    n: int = 512,
    seed: int = 0,
    sh_degree: int = 0,
    splats: Splats | None = None,
) -> dict:
    """How far apart the embeddings of equivalent parameter vectors are, relative to different Gaussians.

    For each method (each codec's latent z, and raw theta = :func:`theta_features` without the hemisphere
    flip, standardised with the originals' statistics) and each variant of :func:`reparameterisations`:
    ``|e(g) - e(g')| / median_{i != j} |e(g_i) - e(g_j)|`` over the ``n`` Gaussians.

    Args:
        splats: the Gaussians (default: ``n`` random training-distribution Gaussians from ``seed``).

    Returns:
        ``{"n", "variants": [...], "methods": {<name>: {"median_distance", "relative": {<variant>: summary},
        "all": summary}}}``, summaries with median, mean, p90, max.
    """
    from .data import random_training_splats

    if splats is None:
        splats = random_training_splats(n, sh_degree, torch.Generator().manual_seed(seed))
    variants = reparameterisations(splats)
    out: dict = {"n": len(splats), "variants": list(variants), "methods": {}}
    theta0 = theta_features(splats, hemisphere=False)
    mean, std = theta0.mean(0), theta0.std(0, unbiased=False)
    std = torch.where(std > 1e-12, std, torch.ones_like(std))

    embedders: dict[str, Callable[[Splats], Tensor]] = {
        name: (lambda s, c=codec: c.encode(s).z.double()) for name, codec in codecs.items()}
    embedders["theta"] = lambda s: (theta_features(s, hemisphere=False) - mean) / std
    for name, embed in embedders.items():
        e0 = embed(splats)
        median = float(torch.pdist(e0).median())
        rel = {v: torch.linalg.vector_norm(embed(s) - e0, dim=-1) / median for v, s in variants.items()}
        out["methods"][name] = {"median_distance": median, "relative": {v: _summary(r) for v, r in rel.items()},
                                "all": _summary(torch.cat(list(rel.values())))}
    return out


# ============================================================================================ generation
def grid_centers(n: int, spacing: float) -> Tensor:
    """(n, 3) centres on a square grid in the z = 0 plane, row-major, centred on the origin."""
    side = max(1, math.ceil(math.sqrt(n)))
    idx = torch.arange(n)
    xy = torch.stack([idx % side, idx // side], -1).double() - (side - 1) / 2
    return torch.cat([xy * spacing, torch.zeros(n, 1, dtype=torch.float64)], -1).float()


def generate(
    codec: VAECodec,
    n: int,
    seed: int = 0,
    centers: Tensor | None = None,
    log_size: float | Tensor = -2.0,
    spacing: float | None = None,
) -> Splats:
    """Decode z ~ N(0, I) into ``n`` new Gaussians.

    Args:
        codec: the model.
        n: number of Gaussians.
        seed: of the latent draw.
        centers: (n, 3) positions; default a grid (:func:`grid_centers`) with ``spacing``.
        log_size: log of each Gaussian's size (its largest standard deviation), a number or (n,).
        spacing: grid spacing; default 6 times the largest size.

    Returns:
        n valid Gaussians: finite values (opacity logits clamped to +-20), unit quaternions, SH of the codec's
        degree.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise LatentSpaceError(f"n must be a positive int, got {n!r}")
    ls = torch.as_tensor(log_size, dtype=torch.float32).expand(n).clone()
    if centers is None:
        step = spacing if spacing is not None else 6.0 * float(ls.max().exp())
        centers = grid_centers(n, step)
    centers = torch.as_tensor(centers, dtype=torch.float32)
    if centers.shape != (n, 3):
        raise LatentSpaceError(f"centers must have shape ({n}, 3), got {tuple(centers.shape)}")
    z = torch.randn(n, codec.latent_dim, generator=torch.Generator().manual_seed(seed))
    out = codec.decode(Latents(centers, ls, z, codec.sh_degree, codec.model_id))
    out = out.replace(quats=out.unit_quats, opacity_logits=out.opacity_logits.clamp(-LOGIT_CLAMP, LOGIT_CLAMP))
    bad = [f for f, t in out.tensors().items() if not torch.isfinite(t).all()]
    if bad:
        raise LatentSpaceError(f"the decoder produced non-finite {', '.join(bad)}")
    return out.validate()


__all__ = [
    "DEFAULT_SIGMAS", "FRAMES", "LatentSpaceError", "cluster_study", "exact_w2", "framing_camera", "generate",
    "grid_centers", "interpolate", "interpolation_study", "latent_spread", "morph_strip", "perturb", "random_pairs",
    "reparameterisations", "robustness", "smoothness", "step_distances", "theta_features", "uniqueness", "unit_frame",
]
