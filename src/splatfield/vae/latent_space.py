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
* Clustering: k-means (k-means++ init) on standardised features, optionally with position; adjusted Rand
  index against known groups.
* Uniqueness: distance between the embeddings of a Gaussian and of re-parameterisations of it (same
  covariance, same colour), relative to the median distance between different Gaussians.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from ..camera import Camera
from ..errors import SplatfieldError
from ..splats import Splats, quat_to_rotmat, rotmat_to_quat
from .codec import Latents, VAECodec

# (stage, done, total): progress of a long study, e.g. ("decode sfvae sigma=0.1", 40000, 152746)
StageProgress = Callable[[str, int, int], None]

DEFAULT_SIGMAS = (0.0, 0.05, 0.1, 0.2, 0.3, 0.5)
THETA_METHODS = ("theta", "theta_linear")
LOGIT_CLAMP = 20.0  # opacity logits of +-inf (opacity exactly 1 / 0) are clamped here where arithmetic needs finite
PSNR_CAP_DB = 100.0  # as splatfield.compare: identical renders would give +inf
# Distinct, saturated colours for cluster labels (label i gets colour i mod len).
PALETTE = (
    (0.90, 0.10, 0.10), (0.10, 0.55, 0.95), (0.15, 0.80, 0.25), (0.95, 0.75, 0.10), (0.65, 0.25, 0.85),
    (0.10, 0.85, 0.85), (0.95, 0.45, 0.70), (0.55, 0.35, 0.15), (0.60, 0.60, 0.60), (0.05, 0.30, 0.25),
)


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


# ============================================================================================ line plot
def _nice_ticks(lo: float, hi: float, target: int = 6) -> list[float]:
    """Round tick values (1, 2, 5 x 10^k steps) covering [lo, hi]."""
    if not math.isfinite(lo) or not math.isfinite(hi):
        return [0.0, 1.0]
    if hi - lo < 1e-12:
        lo, hi = lo - 0.5, hi + 0.5
    raw = (hi - lo) / target
    mag = 10 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 5, 10) if m * mag >= raw)
    first = math.floor(lo / step) * step
    ticks = []
    v = first
    while v <= hi + 1e-9 * step:
        ticks.append(round(v, 10))
        v += step
    if ticks[-1] < hi:
        ticks.append(round(v, 10))
    return ticks


def line_plot(
    x: Sequence[float],
    series: Mapping[str, Sequence[float]],
    title: str = "",
    xlabel: str = "",
    ylabel: str = "",
    size: tuple[int, int] = (640, 420),
) -> np.ndarray:
    """A line plot with markers, axes, ticks, grid and legend, drawn with PIL.

    Args:
        x: (T,) x values shared by every series.
        series: name -> (T,) y values (non-finite values are skipped).
        size: (width, height) in pixels.

    Returns:
        (H, W, 3) uint8 image.
    """
    from PIL import Image, ImageDraw

    w, h = size
    img = Image.new("RGB", (w, h), (255, 255, 255))
    draw = ImageDraw.Draw(img)
    left, right, top, bottom = 64, 16, 30, 46
    ys = [float(v) for vals in series.values() for v in vals if math.isfinite(float(v))]
    yticks = _nice_ticks(min(ys, default=0.0), max(ys, default=1.0))
    xticks = _nice_ticks(min(x), max(x))
    x0, x1, y0, y1 = xticks[0], xticks[-1], yticks[0], yticks[-1]

    def px(xv: float, yv: float) -> tuple[float, float]:
        return (left + (xv - x0) / (x1 - x0) * (w - left - right),
                h - bottom - (yv - y0) / (y1 - y0) * (h - top - bottom))

    for t in yticks:
        _, yy = px(x0, t)
        draw.line([(left, yy), (w - right, yy)], fill=(228, 228, 228))
        label = f"{t:g}"
        draw.text((left - 6 - 6 * len(label), yy - 6), label, fill=(40, 40, 40))
    for t in xticks:
        xx, _ = px(t, y0)
        draw.line([(xx, top), (xx, h - bottom)], fill=(228, 228, 228))
        label = f"{t:g}"
        draw.text((xx - 3 * len(label), h - bottom + 6), label, fill=(40, 40, 40))
    draw.rectangle([left, top, w - right, h - bottom], outline=(40, 40, 40))
    draw.text((left, 8), title, fill=(0, 0, 0))
    draw.text(((w + left - right) / 2 - 3 * len(xlabel), h - 20), xlabel, fill=(0, 0, 0))
    # vertical y label: draw horizontally on its own image, then rotate
    if ylabel:
        tag = Image.new("RGB", (6 * len(ylabel) + 4, 12), (255, 255, 255))
        ImageDraw.Draw(tag).text((2, 0), ylabel, fill=(0, 0, 0))
        tag = tag.rotate(90, expand=True)
        img.paste(tag, (4, int((h - bottom + top) / 2 - tag.size[1] / 2)))
    for i, (name, vals) in enumerate(series.items()):
        colour = tuple(int(255 * c) for c in PALETTE[i % len(PALETTE)])
        pts = [px(float(a), float(b)) for a, b in zip(x, vals, strict=True) if math.isfinite(float(b))]
        if len(pts) > 1:
            draw.line(pts, fill=colour, width=2)
        for xx, yy in pts:
            draw.ellipse([xx - 3, yy - 3, xx + 3, yy + 3], fill=colour)
        ly = top + 8 + 16 * i
        draw.line([(w - right - 120, ly + 6), (w - right - 100, ly + 6)], fill=colour, width=2)
        draw.text((w - right - 94, ly), name, fill=(0, 0, 0))
    return np.asarray(img)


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


def slerp(q0: Tensor, q1: Tensor, t: float) -> Tensor:
    """Spherical linear interpolation of unit quaternions along the shorter arc (q1 -> -q1 if needed).

    Args:
        q0, q1: (N, 4) quaternions (normalised first); t in [0, 1].

    Returns:
        (N, 4) unit quaternions; constant angular velocity in t.
    """
    q0 = torch.nn.functional.normalize(q0, dim=-1)
    q1 = torch.nn.functional.normalize(q1, dim=-1)
    dot = (q0 * q1).sum(-1, keepdim=True)
    q1 = torch.where(dot < 0, -q1, q1)
    dot = dot.abs().clamp(max=1.0)
    angle = torch.acos(dot)
    sin = torch.sin(angle)
    near = sin < 1e-6  # (almost) the same rotation: the normalised lerp is exact to first order
    safe = torch.where(near, torch.ones_like(sin), sin)
    slerped = (torch.sin((1 - t) * angle) * q0 + torch.sin(t * angle) * q1) / safe
    nlerped = torch.nn.functional.normalize(_lerp(q0, q1, t), dim=-1)
    return torch.where(near, nlerped, slerped)


def _theta_frame(a: Splats, b: Splats, t: float, method: str) -> Splats:
    if method == "theta":
        quats = slerp(a.quats, b.quats, t)
    else:
        quats = _lerp(a.quats, b.quats, t)
        # exactly opposite quaternions meet at 0 half-way; keep the splats valid there (a measure-zero case)
        quats = torch.where(quats.norm(dim=-1, keepdim=True) < 1e-12, a.quats, quats)
    return Splats(
        _lerp(a.means, b.means, t), quats, _lerp(a.log_scales, b.log_scales, t),
        _lerp(a.opacity_logits.clamp(-LOGIT_CLAMP, LOGIT_CLAMP), b.opacity_logits.clamp(-LOGIT_CLAMP, LOGIT_CLAMP), t),
        _lerp(a.sh, b.sh, t),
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
        a = Splats(torch.zeros_like(a.means), a.quats, a.log_scales, a.opacity_logits, a.sh)
        b = Splats(torch.zeros_like(b.means), b.quats, b.log_scales, b.opacity_logits, b.sh)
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
    return [Splats((f.means - centre.to(f.dtype)) * factor, f.quats, f.log_scales + math.log(factor), f.opacity_logits,
                   f.sh) for f in frames]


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
def standardise(x: Tensor) -> Tensor:
    """(N, F) -> per-column zero mean, unit variance (constant columns are only centred)."""
    x = x.double()
    std = x.std(0, unbiased=False)
    return (x - x.mean(0)) / torch.where(std > 1e-12, std, torch.ones_like(std))


def theta_features(splats: Splats, hemisphere: bool = True) -> Tensor:
    """(N, 8 + 3K) raw parameters without position: quaternion (normalised), log-scales, opacity logit
    (clamped to +-20), SH flattened. ``hemisphere`` flips quaternions to w >= 0 (q and -q are one rotation;
    the only canonicalisation applied: scales are not sorted)."""
    q = torch.nn.functional.normalize(splats.quats.double(), dim=-1)
    if hemisphere:
        q = torch.where(q[:, :1] < 0, -q, q)
    return torch.cat([q, splats.log_scales.double(),
                      splats.opacity_logits.double().clamp(-LOGIT_CLAMP, LOGIT_CLAMP)[:, None],
                      splats.sh.double().reshape(len(splats), -1)], -1)


def cluster_features(features: Tensor, positions: Tensor | None = None, position_weight: float = 1.0) -> Tensor:
    """Standardised features, optionally with positions appended.

    Positions are centred and divided by one overall scale (keeping the scene's shape), then weighted so
    that at ``position_weight`` 1 the position block has the same total variance as the feature block
    (each standardised feature has variance 1).

    Args:
        features: (N, F); positions: (N, 3) or None.

    Returns:
        (N, F) or (N, F + 3) float64.
    """
    f = standardise(features)
    if positions is None or position_weight == 0:
        return f
    p = positions.double() - positions.double().mean(0)
    p = p / p.pow(2).sum(1).mean().sqrt().clamp_min(1e-12)  # total variance 1
    return torch.cat([f, p * position_weight * math.sqrt(f.shape[1])], -1)


@dataclass
class KMeansResult:
    """labels (N,) int64 in [0, k); centroids (k, F); inertia: sum of squared distances to the centroids."""

    labels: Tensor
    centroids: Tensor
    inertia: float


def _sq_dists(x: Tensor, c: Tensor, chunk: int) -> tuple[Tensor, Tensor]:
    """Nearest centroid and its squared distance per row, in chunks (bounded (chunk, k) memory)."""
    cn = (c * c).sum(1)
    best_d, best_i = [], []
    for s in range(0, len(x), chunk):
        xs = x[s:s + chunk]
        d = ((xs * xs).sum(1, keepdim=True) - 2 * xs @ c.T + cn[None, :]).clamp_min(0)
        v, i = d.min(1)
        best_d.append(v)
        best_i.append(i)
    return torch.cat(best_d), torch.cat(best_i)


def _kmeans_pp(x: Tensor, k: int, g: torch.Generator, chunk: int) -> Tensor:
    centroids = [x[torch.randint(len(x), (1,), generator=g)]]
    d, _ = _sq_dists(x, centroids[0], chunk)
    for _ in range(1, k):
        probs = d if d.sum() > 0 else torch.ones_like(d)  # all points on the centroids: any point will do
        centroids.append(x[torch.multinomial(probs, 1, generator=g)])
        d = torch.minimum(d, _sq_dists(x, centroids[-1], chunk)[0])
    return torch.cat(centroids)


def kmeans(x: Tensor, k: int, seed: int = 0, iters: int = 100, n_init: int = 3, tol: float = 1e-7,
           chunk: int = 32768) -> KMeansResult:
    """Lloyd's k-means with k-means++ initialisation, best of ``n_init`` starts by inertia.

    Args:
        x: (N, F) points (float32 or float64; computed in x's dtype).
        k: clusters, 1 <= k <= N.
        seed: all randomness comes from it (same seed, same labels).
        iters: Lloyd iterations per start (stops early when the inertia improves by less than ``tol``
            relative).

    Empty clusters are re-seeded at the point farthest from its centroid.
    """
    if x.ndim != 2 or len(x) == 0:
        raise LatentSpaceError(f"kmeans needs a non-empty (N, F) tensor, got shape {tuple(x.shape)}")
    if not 1 <= k <= len(x):
        raise LatentSpaceError(f"kmeans needs 1 <= k <= N = {len(x)}, got k = {k}")
    g = torch.Generator().manual_seed(seed)
    best: KMeansResult | None = None
    for _ in range(n_init):
        c = _kmeans_pp(x, k, g, chunk)
        prev = math.inf
        for _ in range(iters):
            d, labels = _sq_dists(x, c, chunk)
            counts = torch.bincount(labels, minlength=k)
            sums = torch.zeros_like(c).index_add_(0, labels, x)
            c = sums / counts.clamp_min(1)[:, None].to(x.dtype)
            for empty in (counts == 0).nonzero().flatten().tolist():
                far = int(d.argmax())
                c[empty] = x[far]
                d[far] = 0
            inertia = float(d.sum())
            if prev - inertia <= tol * max(prev, 1e-30):
                break
            prev = inertia
        d, labels = _sq_dists(x, c, chunk)
        result = KMeansResult(labels, c, float(d.sum()))
        if best is None or result.inertia < best.inertia:
            best = result
    assert best is not None
    return best


def adjusted_rand_index(a: Sequence[int] | Tensor | np.ndarray, b: Sequence[int] | Tensor | np.ndarray) -> float:
    """Adjusted Rand index of two labelings of the same N items (1: identical partitions, ~0: independent).

    ARI = (sum_ij C(n_ij, 2) - E) / ((sum_i C(a_i, 2) + sum_j C(b_j, 2)) / 2 - E), E = sum_i C(a_i, 2)
    sum_j C(b_j, 2) / C(N, 2), with n_ij the contingency table and a_i, b_j its row and column sums.
    Two trivial partitions (both one cluster, or both all singletons) give 1.
    """
    a = np.asarray(a.cpu() if isinstance(a, Tensor) else a).ravel()
    b = np.asarray(b.cpu() if isinstance(b, Tensor) else b).ravel()
    if a.shape != b.shape:
        raise LatentSpaceError(f"labelings have different lengths: {a.size} and {b.size}")
    n = a.size
    if n < 2:
        return 1.0
    _, ai = np.unique(a, return_inverse=True)
    _, bi = np.unique(b, return_inverse=True)
    table = np.zeros((ai.max() + 1, bi.max() + 1), dtype=np.float64)
    np.add.at(table, (ai, bi), 1.0)

    def comb2(v: np.ndarray) -> float:
        return float((v * (v - 1) / 2).sum())

    index = comb2(table)
    sa, sb = comb2(table.sum(1)), comb2(table.sum(0))
    expected = sa * sb / (n * (n - 1) / 2)
    maximum = (sa + sb) / 2
    if maximum == expected:
        return 1.0
    return (index - expected) / (maximum - expected)


def composite(a: Splats, b: Splats, normalise: bool = True, gap: float = 0.25) -> tuple[Splats, Tensor]:
    """Two scenes side by side, with ground-truth labels 0 (from ``a``) and 1 (from ``b``).

    ``normalise`` scales each scene (means and scales together: the same scene, smaller or larger) so its
    robust extent (2-98% centre quantiles, largest axis) is 1, so absolute splat size is not a trivial cue
    for raw theta. Both are centred, then ``b`` is shifted along x by 1 + ``gap`` extents so they do not
    overlap.

    Returns:
        splats (Na + Nb) and labels (Na + Nb,) int64.
    """
    from ..orbit import robust_bounds

    parts = []
    for s in (a, b):
        lo, hi = robust_bounds(s.means)
        scale = 1.0 / max(float(np.max(hi - lo)), 1e-12) if normalise else 1.0
        centre = torch.as_tensor((lo + hi) / 2, dtype=s.dtype)
        parts.append(Splats((s.means - centre) * scale, s.quats, s.log_scales + math.log(scale), s.opacity_logits,
                            s.sh))
    extent = 1.0
    if not normalise:
        extent = max(float(np.max(hi - lo)) for lo, hi in (robust_bounds(p.means) for p in parts))
    shifted = Splats(parts[1].means + torch.tensor([(1.0 + gap) * extent, 0.0, 0.0], dtype=a.dtype),
                     parts[1].quats, parts[1].log_scales, parts[1].opacity_logits, parts[1].sh)
    labels = torch.cat([torch.zeros(len(a), dtype=torch.int64), torch.ones(len(b), dtype=torch.int64)])
    return Splats.concat([parts[0], shifted]), labels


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
            labels = kmeans(cluster_features(f, pos, position_weight), k, seed).labels
            out["ari"][name][key] = adjusted_rand_index(labels, truth)
            out["labels"][name][key] = labels
    return out


def false_colour(splats: Splats, labels: Tensor, palette: Sequence[Sequence[float]] = PALETTE) -> Splats:
    """The splats with their colour replaced by their label's palette colour (SH degree 0)."""
    from ..sh import rgb_to_sh

    colours = torch.tensor(palette, dtype=splats.dtype)[torch.as_tensor(labels) % len(palette)]
    return Splats(splats.means, splats.quats, splats.log_scales, splats.opacity_logits, rgb_to_sh(colours)[:, None, :])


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
        return Splats(splats.means, -q if negate else q, log_scales, splats.opacity_logits, splats.sh)

    cyc = [1, 2, 0]
    cycled = rot[..., cyc]
    swapped = torch.stack([rot[..., 1], rot[..., 0], -rot[..., 2]], -1)
    flip = torch.tensor([-1.0, -1.0, 1.0], dtype=rot.dtype)
    return {
        "negate_quat": Splats(splats.means, -splats.unit_quats, ls, splats.opacity_logits, splats.sh),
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
    out = Splats(out.means, out.unit_quats, out.log_scales, out.opacity_logits.clamp(-LOGIT_CLAMP, LOGIT_CLAMP),
                 out.sh)
    bad = [f for f, t in out.tensors().items() if not torch.isfinite(t).all()]
    if bad:
        raise LatentSpaceError(f"the decoder produced non-finite {', '.join(bad)}")
    return out.validate()


__all__ = [
    "DEFAULT_SIGMAS", "FRAMES", "KMeansResult", "LatentSpaceError", "PALETTE", "adjusted_rand_index",
    "cluster_features", "cluster_study", "composite", "exact_w2", "false_colour", "framing_camera", "generate",
    "grid_centers", "interpolate", "interpolation_study", "kmeans", "latent_spread", "line_plot", "morph_strip",
    "perturb", "random_pairs", "reparameterisations", "robustness", "slerp", "smoothness",
    "standardise", "step_distances", "theta_features", "uniqueness", "unit_frame",
]
