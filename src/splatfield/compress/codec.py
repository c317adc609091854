"""The quantised splatfield codec: one quality knob, steps per splat from its importance, streams in Morton order.

Pipeline (each step also usable alone):

1. :func:`analyse` (independent of the quality): drops Gaussians that can never show (opacity < 1/255),
   canonicalises each ellipsoid (scales sorted in descending order; of the four rotations left, the one
   nearest the identity, w >= 0) and computes each Gaussian's significance S_i, the sum of alpha x T over
   the pixels of auto-framed views (:mod:`~splatfield.compress.significance`).
2. :func:`quantize` at quality ``q``: Gaussians whose LightGaussian score (S_i x normalised volume^0.1)
   is more than ``PRUNE_MARGIN + PRUNE_SLOPE q`` octaves (in 0.5 log2 units) below the reference are pruned.
   The rest get a level ``l_i = clamp(floor(0.5 log2(w_ref / w_i)), 0, levels - 1)`` from their error
   weight w_i = S_i x opacity (about the sum of (alpha_i T_i)^2: how much an error of theirs shows), and every
   quantisation step of theirs is ``min(2^(l_i - q), MAX_STEP_FACTOR)`` times its attribute's base step. The
   exponent 0.5 is high-rate theory's optimum: a value whose errors weigh w needs a step proportional to
   w^-1/2. SH bands are kept per Gaussian and refit (:mod:`~splatfield.compress.sh_reduce`).
3. :func:`to_streams` / :func:`from_streams`: the integers entropy coded (:mod:`~splatfield.compress.entropy`,
   one model per attribute component and level), positions as Morton-ordered cells with a precision per
   splat (:mod:`~splatfield.compress.positions`).
4. :func:`dequantize`: the decoded scene, the same function for the encoder's prediction and the decoder.

Base steps at quality 0 (the ``STEP_*`` constants), and the validation experiments that set them:
docs/COMPRESSION.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch

from ..camera import Camera
from ..errors import SplatFormatError
from ..geometry import canonical_rotation
from ..sh import C0, num_sh_coeffs
from ..splats import Splats
from . import positions, predict
from .container import SfzReader
from .entropy import EntropyError, Reader, decode_ints, encode_ints, write_varint
from .prune import keep_above
from .quantize import dequantize as scale_ints
from .quantize import quantize as round_to
from .quantize import vector_quantize, ycocg_forward, ycocg_inverse
from .sh_reduce import kept_degrees, refit, view_directions
from .significance import global_significance, significance_cameras, volume_factor

# ---- base steps at quality 0 and level 0 (calibrated on validation scenes: docs/COMPRESSION.md) -------------
STEP_COLOR = 1 / 256  # colour units (0..1)
STEP_LOG_OPACITY = 1 / 128  # natural log of the opacity (errors weigh as (error / opacity)^2: see quantize)
STEP_LOG_SCALE = 1 / 80  # natural-log units: relative size error below 0.7%
STEP_ROTATION = 1 / 256  # quaternion components (about 0.45 degrees)
STEP_POSITION = 1 / 80  # in units of the size of the scene's smaller splats (see SIZE_QUANTILE)
# SH coefficients: the basis is orthonormal (C0^2 = 1 / 4 pi), so STEP_COLOR / C0 gives every coefficient the
# colour error of the DC term; 0.8 times that balanced the measured rate-distortion slopes
STEP_SH = 0.8 * STEP_COLOR / C0
PRUNE_MARGIN = 4.0  # prune where lambda > PRUNE_MARGIN + PRUNE_SLOPE q (a removed splat costs its whole colour)
PRUNE_SLOPE = 0.5
SH_KEEP = 0.25  # keep a band while its RMS coefficient is at least sqrt(SH_KEEP) = 1/2 of the splat's step
IMPORTANCE_QUANTILE = 0.9  # S_ref: Gaussians above it all get level 0
SIZE_QUANTILE = 0.05  # the scene's "small splat" size: position steps and the thin-axis floor follow it
THIN_FLOOR = 6.0  # log-scales are clamped at log(small size) - 6: thinner axes render the same (0.3 px blur)
# Steps grow no further than this many base steps: beyond it, errors stop being small perturbations (an
# opacity step of e^0.5 rounds a half-transparent splat to opaque) and pruning is the better trade
MAX_STEP_FACTOR = 64.0
MIN_OPACITY = 1 / 255  # the renderer skips alpha below this: such Gaussians never show
MAX_POSITION_LEVEL = 30
VQ_ROWS_PER_ENTRY, VQ_MIN, VQ_MAX = 16, 16, 4096  # SH codebooks (sh_vq): about 16 splats per entry
MAX_GRID_BITS = 40  # a scene spanning more than 2^40 finest steps gets a coarser finest step



@dataclass(frozen=True)
class Settings:
    """How :func:`analyse` and :func:`quantize` work (the quality itself is :func:`quantize`'s argument).

    Attributes:
        prune: prune by significance (else only never-visible opacities < 1/255 go).
        levels: importance levels; 1 gives every Gaussian the same steps (no significance needed).
        views: orbit views for significance, spread over three elevations.
        view_width, view_height: their size in pixels.
        sh_refit: refit kept SH bands over the directions the Gaussian is seen from (else truncate).
        mask_steps: when > 0, also learn a Compact3DGS keep-mask for this many steps on the significance
            views (:func:`~splatfield.compress.prune.learn_mask`); masked-out Gaussians are pruned at every
            quality.
        sh_vq: code SH bands with one significance-weighted k-means codebook per band (shared steps)
            instead of per-splat scalar steps (see docs/COMPRESSION.md for when it pays: rarely).
    """

    prune: bool = True
    levels: int = 6
    views: int = 12
    view_width: int = 320
    view_height: int = 240
    sh_refit: bool = True
    sh_vq: bool = False
    mask_steps: int = 0

    def __post_init__(self) -> None:
        if not 1 <= self.levels <= 16:
            raise ValueError(f"levels must be in 1..16, got {self.levels}")
        if self.views < 0 or self.view_width < 1 or self.view_height < 1:
            raise ValueError("views must be >= 0 and the view size at least 1x1")


@dataclass
class Analysis:
    """The quality-independent part of encoding.

    Attributes:
        splats: the visible Gaussians, canonical (unit quaternions nearest the identity, w >= 0; log-scales
            sorted in descending order), float64.
        significance: (N,) sum of alpha x T over the views' pixels, or None when levels == 1 and not pruning.
        centres: (V, 3) camera centres the SH refit fits to (empty: truncation).
        original_count: Gaussians in the input, before anything was removed.
        settings: the settings used.
    """

    splats: Splats
    significance: np.ndarray | None
    centres: np.ndarray
    original_count: int
    settings: Settings


@dataclass
class Quantized:
    """A scene as the integers the streams hold, in storage order, and the parameters that decode them.

    Attributes:
        params: JSON-ready decoding parameters (steps, levels, position grid).
        levels: (N,) importance level per splat.
        scales: (N, 3) quantised log-scales, descending per row.
        rotations: (N, 3) quantised x, y, z of the canonical quaternion (w >= 0 is derived).
        cells: (N, 3) position grid cells at each splat's own precision.
        cell_bits: the position stream's cell size (positions.choose_cell_bits).
        colors: (N, 3) quantised RGB of the DC term.
        opacities: (N,) quantised opacity.
        sh_degrees: (N,) kept SH degree per splat.
        sh: (N, K - 1, 3) quantised SH bands 1.. (zero beyond each splat's degree).
        sh_labels: (N, degree) codebook entry of each splat's bands (-1 where not kept), with ``sh_vq``.
        sh_codebooks: per band b, (K_b, 2b + 1, 3) codebook integers, with ``sh_vq``; ``sh`` then holds each
            splat's entries gathered.
        source: (N,) row of each splat in the analysis' splats (encoder side only; None when decoded).
        continuous: the values these integers round, after pruning and SH reduction (encoder side only).
        info: counts of the encoder's steps (input, visible, kept), for the settings record.
    """

    params: dict[str, Any]
    levels: np.ndarray
    scales: np.ndarray
    rotations: np.ndarray
    cells: np.ndarray
    cell_bits: int
    colors: np.ndarray
    opacities: np.ndarray
    sh_degrees: np.ndarray
    sh: np.ndarray
    sh_labels: np.ndarray | None = None
    sh_codebooks: list[np.ndarray] | None = None
    source: np.ndarray | None = None
    continuous: Splats | None = None
    info: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.levels)

    @property
    def sh_degree(self) -> int:
        return int(self.params["sh_degree"])


# ---------------------------------------------------------------------------------------------- analysis
def canonical(splats: Splats) -> Splats:
    """Each Gaussian as the canonical one of its 24 parameterisations (geometry.canonical_rotation), float64."""
    s = splats.detach().to("cpu", torch.float64)
    quats, log_scales = canonical_rotation(s.quats, s.log_scales)
    return Splats(means=s.means, quats=quats, log_scales=log_scales, opacity_logits=s.opacity_logits, sh=s.sh)


def analyse(splats: Splats, settings: Settings = Settings(), cameras: Sequence[Camera] = (),
            on_view: Callable[[int], None] | None = None) -> Analysis:
    """Visible Gaussians in canonical form, with their significance on the settings' views plus ``cameras``."""
    visible = splats.opacities.detach().cpu() >= MIN_OPACITY
    s = canonical(splats[visible.to(splats.device)])
    needs_scores = (settings.prune or settings.levels > 1) and len(s) > 0
    cams = significance_cameras(s, settings.views, settings.view_width, settings.view_height, cameras) \
        if needs_scores or settings.sh_refit else []
    sig = global_significance(s.to(dtype=torch.float32), cams, on_view) if needs_scores else None
    if settings.mask_steps and sig is not None:
        from ..render import render
        from .prune import learn_mask

        with torch.no_grad():
            targets = [render(s.to(dtype=torch.float32), c).rgb for c in cams]
        sig = np.where(learn_mask(s, cams, targets, settings.mask_steps), sig, 0.0)
    centres = np.array([c.center for c in cams]).reshape(-1, 3) if settings.sh_refit else np.zeros((0, 3))
    return Analysis(s, sig, centres, len(splats), settings)


def importance(weights: np.ndarray) -> np.ndarray:
    """(N,) lambda_i = 0.5 log2(w_ref / w_i) (+inf where w_i = 0); w_ref = the IMPORTANCE_QUANTILE of the
    positive weights."""
    positive = weights[weights > 0]
    if len(positive) == 0:
        return np.zeros(len(weights))
    ref = np.quantile(positive, IMPORTANCE_QUANTILE)
    with np.errstate(divide="ignore"):
        return 0.5 * (np.log2(ref) - np.log2(weights))


def error_weights(analysis: Analysis) -> np.ndarray:
    """(N,) how much a Gaussian's colour, shape and position errors weigh in the images: sum over pixels of
    (alpha_i T_i)^2, approximated by significance x opacity (a pixel's error is alpha_i T_i times the
    attribute's error, squared and summed)."""
    assert analysis.significance is not None
    return analysis.significance * analysis.splats.opacities.numpy()


def prune_scores(analysis: Analysis) -> np.ndarray:
    """(N,) LightGaussian's pruning score: significance x normalised volume^0.1."""
    assert analysis.significance is not None
    return analysis.significance * volume_factor(analysis.splats.log_scales)


# ---------------------------------------------------------------------------------------------- steps
def step_factor(levels: np.ndarray, quality: float) -> np.ndarray:
    """Per splat, its steps over the base steps: 2^(level - quality), at most MAX_STEP_FACTOR."""
    return np.minimum(np.exp2(levels.astype(np.float64) - quality), MAX_STEP_FACTOR)


def position_levels(scales: np.ndarray, levels: np.ndarray, params: dict[str, Any]) -> np.ndarray:
    """(N,) position precision level p_i: log2 of the splat's size over the scene's small size (its two
    larger axes, decoded), plus its importance level."""
    step = params["step"]["log_scale"] * step_factor(levels, params["quality"])
    size_log = (scales[:, 0] + scales[:, 1]).astype(np.float64) * step / 2
    octaves = np.floor((size_log - params["small_log_size"]) / math.log(2))
    # the importance part in whole octaves, capped as step_factor caps the other steps
    cap = max(math.floor(math.log2(MAX_STEP_FACTOR) + params["quality"]), 0)
    return np.clip(octaves, 0, MAX_POSITION_LEVEL).astype(np.int64) + np.minimum(levels, cap)


def base_steps() -> dict[str, float]:
    """Steps at quality 0 and level 0 of the attributes that have one (positions: see :func:`quantize`)."""
    return {"color": STEP_COLOR, "log_opacity": STEP_LOG_OPACITY, "log_scale": STEP_LOG_SCALE,
            "rotation": STEP_ROTATION, "sh": STEP_SH}


# ---------------------------------------------------------------------------------------------- quantize
def quantize(analysis: Analysis, quality: float, prune_offset: float = 0.0) -> Quantized:
    """The scene at ``quality`` (each +1 halves every step: about +6 dB), as integers in storage order.

    ``prune_offset`` moves the pruning threshold (PRUNE_MARGIN + prune_offset + PRUNE_SLOPE q; negative prunes
    more): which trade of pruning against finer steps is smallest at a fidelity depends on the scene, so the
    target search tries several (:mod:`~splatfield.compress.pipeline`)."""
    st = analysis.settings
    s = analysis.splats
    n = len(s)
    scored = analysis.significance is not None
    lam = importance(error_weights(analysis)) if scored else np.zeros(n)
    keep = np.ones(n, dtype=bool)
    if st.prune and scored:  # keep lambda <= threshold, i.e. -lambda >= -threshold
        keep = keep_above(-importance(prune_scores(analysis)),
                          -(PRUNE_MARGIN + prune_offset + PRUNE_SLOPE * quality))
    s = s[torch.from_numpy(keep)]
    lam = lam[keep]
    levels = np.clip(np.floor(lam), 0, st.levels - 1).astype(np.int64)
    steps = base_steps()
    f = step_factor(levels, quality)

    ls = s.log_scales.numpy()
    size_log = (ls[:, 0] + ls[:, 1]) / 2
    small = float(np.quantile(size_log, SIZE_QUANTILE)) if len(s) else 0.0
    degree = s.sh_degree
    params: dict[str, Any] = {
        "quality": float(quality), "levels": st.levels, "sh_degree": degree, "step": steps,
        "small_log_size": small, "thin_floor": small - THIN_FLOOR, "sh_vq": False,
    }

    # SH: drop weak bands per splat, refit the rest
    sh = s.sh
    sh_degrees = np.zeros(len(s), dtype=np.int64)
    if degree > 0:
        sh_step = torch.from_numpy(steps["sh"] * f)
        counts = torch.tensor([3.0 * (2 * b + 1) for b in range(1, degree + 1)], dtype=torch.float64)
        thresholds = SH_KEEP * sh_step[:, None] ** 2 * counts[None]
        deg = kept_degrees(sh, thresholds)
        dirs = view_directions(s.means, torch.from_numpy(analysis.centres)) if len(analysis.centres) else None
        sh = refit(sh, deg, dirs)
        sh_degrees = deg.numpy().astype(np.int64)
        params["sh_degree"] = int(sh_degrees.max(initial=0))
    degree = params["sh_degree"]

    scales = round_to(np.maximum(ls, params["thin_floor"]), (steps["log_scale"] * f)[:, None])
    rotations = round_to(s.quats.numpy()[:, 1:], (steps["rotation"] * f)[:, None])
    colors = round_to(sh[:, 0].numpy() * C0 + 0.5, (steps["color"] * f)[:, None])
    # log-opacity: an opacity error weighs (alpha T)^2 / alpha^2 times what a colour error of the same size
    # weighs, so equal-weight steps are proportional to the opacity: uniform in its log. Never zero.
    opacities = np.minimum(round_to(np.log(s.opacities.numpy()), steps["log_opacity"] * f), 0)
    sh_labels = sh_books = None
    if st.sh_vq and degree > 0:
        params["sh_vq"] = True
        w = error_weights(analysis)[keep] if scored else np.ones(len(s))
        sh_labels, sh_books = _sh_codebooks(sh, sh_degrees, degree, w,
                                            steps["sh"] * step_factor(np.zeros(1), quality)[0])
        sh_k = gather_sh(sh_labels, sh_books, degree)
    else:
        sh_k = round_to(sh[:, 1:num_sh_coeffs(degree)].numpy(), (steps["sh"] * f)[:, None, None])
        sh_k[np.arange(sh_k.shape[1])[None, :] >= (sh_degrees[:, None] + 1) ** 2 - 1] = 0

    means = s.means.numpy()
    source = np.flatnonzero(keep)

    p = position_levels(scales, levels, params)
    origin = means.min(0) if len(means) else np.zeros(3)
    s0 = STEP_POSITION * math.exp(small) * 2.0 ** -quality
    span = float((means.max(0) - origin).max()) if len(means) else 0.0
    s0 = max(s0, span / 2.0 ** MAX_GRID_BITS)
    params["origin"] = [float(v) for v in origin]
    params["position_step"] = s0
    cells = positions.grid_coords(means, origin, s0, p)
    cell_bits = positions.choose_cell_bits(cells, p)
    order = positions.morton_order(cells, p, cell_bits)
    info = {"input_count": analysis.original_count, "visible_count": n, "kept_count": int(len(order)),
            "prune_offset": float(prune_offset)}
    rows = torch.from_numpy(order)
    continuous = Splats(means=s.means[rows], quats=s.quats[rows], log_scales=s.log_scales[rows],
                        opacity_logits=s.opacity_logits[rows], sh=sh[rows, :num_sh_coeffs(degree)])
    return Quantized(params, levels[order], scales[order], rotations[order], cells[order], cell_bits,
                     colors[order], opacities[order], sh_degrees[order], sh_k[order],
                     sh_labels[order] if sh_labels is not None else None, sh_books, source[order], continuous, info)


def _sh_codebooks(sh: torch.Tensor, sh_degrees: np.ndarray, degree: int, weights: np.ndarray, step: float
                  ) -> tuple[np.ndarray, list[np.ndarray]]:
    """Per band 1..degree, a codebook (integers in ``step`` units) of the kept bands' coefficient vectors,
    weighted by the splats' error weights, and each splat's entry (-1 where the band is not kept)."""
    labels = np.full((len(sh), degree), -1, dtype=np.int64)
    books = []
    for b in range(1, degree + 1):
        rows = np.flatnonzero(sh_degrees >= b)
        if len(rows) == 0:
            books.append(np.zeros((0, 2 * b + 1, 3), dtype=np.int64))
            continue
        x = sh[torch.from_numpy(rows), b * b:(b + 1) ** 2].reshape(len(rows), -1).to(torch.float64) / step
        k = int(np.clip(2 ** round(math.log2(max(len(rows) / VQ_ROWS_PER_ENTRY, 1))), VQ_MIN, VQ_MAX))
        c, lab = vector_quantize(x, torch.from_numpy(weights[rows]).clamp_min(1e-12), k, seed=b)
        books.append(np.rint(c.numpy()).astype(np.int64).reshape(-1, 2 * b + 1, 3))
        labels[rows, b - 1] = lab.numpy()
    return labels, books


def gather_sh(labels: np.ndarray, books: list[np.ndarray], degree: int) -> np.ndarray:
    """(N, K - 1, 3) SH integers from per-band codebook entries (zeros where a band is not kept)."""
    out = np.zeros((len(labels), num_sh_coeffs(degree) - 1, 3), dtype=np.int64)
    for b in range(1, degree + 1):
        rows = labels[:, b - 1] >= 0
        out[rows, b * b - 1:(b + 1) ** 2 - 1] = books[b - 1][labels[rows, b - 1]]
    return out


# ---------------------------------------------------------------------------------------------- dequantize
def dequantize(q: Quantized) -> Splats:
    """The decoded scene (float32) that :func:`quantize` predicts and the decoder reproduces bit for bit."""
    pr = q.params
    st = pr["step"]
    f = step_factor(q.levels, pr["quality"])
    log_scales = scale_ints(q.scales, (st["log_scale"] * f)[:, None])
    xyz = scale_ints(q.rotations, (st["rotation"] * f)[:, None])
    w = np.sqrt(np.maximum(1.0 - (xyz ** 2).sum(1), 0.0))
    quats = np.concatenate([w[:, None], xyz], 1)
    p = position_levels(q.scales, q.levels, pr)
    means = positions.grid_centres(q.cells, np.asarray(pr["origin"], dtype=np.float64), pr["position_step"], p)
    degree = pr["sh_degree"]
    sh = np.zeros((len(q), num_sh_coeffs(degree), 3))
    sh[:, 0] = (scale_ints(q.colors, (st["color"] * f)[:, None]) - 0.5) / C0
    sh_f = step_factor(np.zeros(len(q)), pr["quality"]) if pr.get("sh_vq") else f  # codebooks: one step
    sh[:, 1:] = scale_ints(q.sh[:, :num_sh_coeffs(degree) - 1], (st["sh"] * sh_f)[:, None, None])
    log_alpha = np.minimum(scale_ints(q.opacities, st["log_opacity"] * f), 0.0)
    with np.errstate(divide="ignore"):
        logits = log_alpha - np.log(-np.expm1(log_alpha))  # log(a / (1 - a)); +inf at a = 1
    return Splats.from_numpy(means=means, quats=quats, log_scales=log_scales, opacity_logits=logits, sh=sh)


# ---------------------------------------------------------------------------------------------- streams
def _ctx(levels: np.ndarray, components: int, n_levels: int) -> np.ndarray:
    """Context of each value of an (N, components) array: component * n_levels + level."""
    return (np.arange(components)[None, :] * n_levels + levels[:, None]).reshape(-1)


def _predicted_steps(levels: np.ndarray, params: dict[str, Any]) -> dict[str, np.ndarray]:
    """(N,) step of each splat per predicted stream: what :mod:`~splatfield.compress.predict` requantises by."""
    f = step_factor(levels, params["quality"])
    st = params["step"]
    return {"scales": st["log_scale"] * f, "rotations": st["rotation"] * f, "colors": st["color"] * f,
            "opacities": st["log_opacity"] * f}


def _encode_predicted(rows: np.ndarray, steps: np.ndarray, levels: np.ndarray, n_levels: int) -> bytes:
    """A predicted stream of (N, C) rows, each residual's context its component and its splat's level."""
    c = rows.shape[1]
    ctx = _ctx(levels, c, n_levels)
    return predict.encode_rows(rows, steps, lambda res: encode_ints(res, ctx, c * n_levels))


def _decode_predicted(data: bytes, steps: np.ndarray, levels: np.ndarray, n_levels: int, c: int) -> np.ndarray:
    ctx = _ctx(levels, c, n_levels)
    return predict.decode_rows(data, steps, c, lambda block: decode_ints(block, c * len(levels), ctx, c * n_levels))


def to_streams(q: Quantized) -> list[tuple[str, bytes]]:
    """The named streams of ``q`` in decoding order (see docs/FORMAT-SFZ.md)."""
    lv = q.params["levels"]
    scale_sym = np.stack([q.scales[:, 0], q.scales[:, 0] - q.scales[:, 1], q.scales[:, 1] - q.scales[:, 2]], 1)
    p = position_levels(q.scales, q.levels, q.params)
    steps = _predicted_steps(q.levels, q.params)
    out = [
        ("levels", encode_ints(q.levels)),
        ("scales", _encode_predicted(scale_sym, steps["scales"], q.levels, lv)),
        ("rotations", _encode_predicted(q.rotations, steps["rotations"], q.levels, lv)),
        ("positions", positions.encode(q.cells, p, q.cell_bits)),
        ("colors", _encode_predicted(ycocg_forward(q.colors), steps["colors"], q.levels, lv)),
        ("opacities", _encode_predicted(q.opacities[:, None], steps["opacities"], q.levels, lv)),
    ]
    if q.sh_degree > 0:
        out.append(("sh_degrees", encode_ints(q.sh_degrees)))
        if q.sh_codebooks is not None and q.sh_labels is not None:
            out += _vq_streams(q)
        else:
            values, contexts = _sh_layout(q.sh_degrees, q.levels, lv, q.sh_degree)
            out.append(("sh", encode_ints(ycocg_forward(q.sh)[values], contexts, 9 * lv)))
    return out


def _vq_streams(q: Quantized) -> list[tuple[str, bytes]]:
    """``sh_codebook``: per band a varint entry count, then one symbol block of every entry's YCoCg-R integers
    (context (band - 1) * 3 + channel); ``sh_labels``: the kept bands' entries, band 1 of every splat that
    keeps it first (context band - 1)."""
    assert q.sh_codebooks is not None and q.sh_labels is not None
    head = bytearray()
    values, contexts = [], []
    for b, book in enumerate(q.sh_codebooks, start=1):
        write_varint(head, len(book))
        values.append(ycocg_forward(book).reshape(-1))
        contexts.append(np.tile((b - 1) * 3 + np.arange(3), len(book) * (2 * b + 1)))
    book_block = encode_ints(np.concatenate(values), np.concatenate(contexts), 9)
    kept = [q.sh_labels[q.sh_labels[:, b] >= 0, b] for b in range(q.sh_labels.shape[1])]
    label_block = encode_ints(np.concatenate(kept), np.repeat(np.arange(len(kept)), [len(k) for k in kept]),
                              len(kept))
    return [("sh_codebook", bytes(head) + book_block), ("sh_labels", label_block)]


def _sh_layout(sh_degrees: np.ndarray, levels: np.ndarray, n_levels: int, degree: int
               ) -> tuple[np.ndarray, np.ndarray]:
    """Which entries of the (N, K - 1, 3) SH integers are stored, band by band (band 1 of every splat that
    keeps it, then band 2, ...), and each one's context ((band - 1) * 3 + channel) * n_levels + level."""
    n = len(sh_degrees)
    coeff_band = np.repeat(np.arange(1, degree + 1), [2 * b + 1 for b in range(1, degree + 1)])
    mask = np.zeros((n, len(coeff_band), 3), dtype=bool)
    ctx = np.zeros((n, len(coeff_band), 3), dtype=np.int64)
    mask[:] = (sh_degrees[:, None] >= coeff_band[None, :])[..., None]
    ctx[:] = (((coeff_band[None, :, None] - 1) * 3 + np.arange(3)[None, None, :]) * n_levels
              + levels[:, None, None])
    # band-major order: sort the stored entries by band, stably (splat, coefficient, channel within a band)
    flat = np.flatnonzero(mask.reshape(-1))
    band_of = np.broadcast_to(coeff_band[None, :, None], mask.shape).reshape(-1)[flat]
    flat = flat[np.argsort(band_of, kind="stable")]
    idx = np.unravel_index(flat, mask.shape)
    return idx, ctx[idx]


def _decode(reader: SfzReader, name: str, fn: Callable[[bytes], Any]) -> Any:
    data = reader.stream(name)
    try:
        return fn(data)
    except (EntropyError, ValueError, IndexError, OverflowError) as e:
        raise SplatFormatError(f"{reader.path}: stream {name!r} cannot be decoded: {e}") from None


def _check_params(params: Any, path: str) -> dict[str, Any]:
    try:
        step = params["step"]
        checked = {
            "quality": float(params["quality"]), "levels": int(params["levels"]),
            "sh_degree": int(params["sh_degree"]),
            "step": {k: float(step[k]) for k in ("color", "log_opacity", "log_scale", "rotation", "sh")},
            "small_log_size": float(params["small_log_size"]), "thin_floor": float(params["thin_floor"]),
            "origin": [float(v) for v in params["origin"]], "position_step": float(params["position_step"]),
            "sh_vq": bool(params.get("sh_vq", False)),
        }
    except (KeyError, TypeError, ValueError) as e:
        raise SplatFormatError(f"{path}: the settings lack or mangle a decoding parameter ({e})") from None
    if not (1 <= checked["levels"] <= 16 and 0 <= checked["sh_degree"] <= 3 and len(checked["origin"]) == 3
            and checked["position_step"] > 0 and all(v > 0 for v in checked["step"].values())):
        raise SplatFormatError(f"{path}: the settings hold decoding parameters out of range")
    return checked


def from_streams(reader: SfzReader) -> Quantized:
    """Read the streams of an open .sfz file back into :class:`Quantized` (one stream in memory at a time).

    Raises:
        SplatFormatError: naming the first stream that is missing, corrupt or undecodable.
    """
    h = reader.header
    params = _check_params(h.settings.get("params"), reader.path)
    n, lv, degree = h.count, params["levels"], params["sh_degree"]
    levels = _decode(reader, "levels", lambda d: decode_ints(d, n))
    if n and (levels.min() < 0 or levels.max() >= lv):
        raise SplatFormatError(f"{reader.path}: stream 'levels' holds levels outside 0..{lv - 1}")

    steps = _predicted_steps(levels, params)

    def predicted(name: str, c: int) -> np.ndarray:
        return _decode(reader, name, lambda d: _decode_predicted(d, steps[name], levels, lv, c))

    sym = predicted("scales", 3)
    scales = np.stack([sym[:, 0], sym[:, 0] - sym[:, 1], sym[:, 0] - sym[:, 1] - sym[:, 2]], 1)
    rotations = predicted("rotations", 3)
    p = position_levels(scales, levels, params)
    cells, cell_bits = _decode(reader, "positions", lambda d: positions.decode(d, p))
    colors = ycocg_inverse(predicted("colors", 3))
    opacities = predicted("opacities", 1)[:, 0]
    sh_degrees = np.zeros(n, dtype=np.int64)
    sh = np.zeros((n, num_sh_coeffs(degree) - 1, 3), dtype=np.int64)
    if degree > 0:
        sh_degrees = _decode(reader, "sh_degrees", lambda d: decode_ints(d, n))
        if n and (sh_degrees.min() < 0 or sh_degrees.max() > degree):
            raise SplatFormatError(f"{reader.path}: stream 'sh_degrees' holds degrees outside 0..{degree}")
        if params["sh_vq"]:
            books = _decode(reader, "sh_codebook", lambda d: _read_codebooks(d, degree))
            sh_labels = _decode(reader, "sh_labels", lambda d: _read_labels(d, sh_degrees, books))
            return Quantized(params, levels, scales, rotations, cells, cell_bits, colors, opacities, sh_degrees,
                             gather_sh(sh_labels, books, degree), sh_labels, books)
        idx, ctx = _sh_layout(sh_degrees, levels, lv, degree)

        def sh_of(d: bytes) -> np.ndarray:
            ycc = np.zeros_like(sh)
            ycc[idx] = decode_ints(d, len(ctx), ctx, 9 * lv)
            return ycocg_inverse(ycc)

        sh = _decode(reader, "sh", sh_of)
    return Quantized(params, levels, scales, rotations, cells, cell_bits, colors, opacities, sh_degrees, sh)


def _read_codebooks(data: bytes, degree: int) -> list[np.ndarray]:
    r = Reader(data)
    sizes = [r.varint() for _ in range(degree)]
    if any(k > VQ_MAX for k in sizes):
        raise EntropyError(f"a codebook of {max(sizes)} entries (at most {VQ_MAX})")
    contexts = np.concatenate([np.tile((b - 1) * 3 + np.arange(3), k * (2 * b + 1))
                               for b, k in enumerate(sizes, start=1)])
    flat = decode_ints(r.rest(), len(contexts), contexts, 9)
    books, start = [], 0
    for b, k in enumerate(sizes, start=1):
        size = k * (2 * b + 1) * 3
        books.append(ycocg_inverse(flat[start:start + size].reshape(k, 2 * b + 1, 3)))
        start += size
    return books


def _read_labels(data: bytes, sh_degrees: np.ndarray, books: list[np.ndarray]) -> np.ndarray:
    degree = len(books)
    kept = [np.flatnonzero(sh_degrees >= b) for b in range(1, degree + 1)]
    flat = decode_ints(data, sum(len(k) for k in kept), np.repeat(np.arange(degree), [len(k) for k in kept]),
                       degree)
    labels = np.full((len(sh_degrees), degree), -1, dtype=np.int64)
    start = 0
    for b, rows in enumerate(kept):
        lab = flat[start:start + len(rows)]
        if len(lab) and (lab.min() < 0 or lab.max() >= len(books[b])):
            raise EntropyError(f"band {b + 1} refers to codebook entries beyond its {len(books[b])}")
        labels[rows, b] = lab
        start += len(rows)
    return labels


# ---------------------------------------------------------------------------------------------- settings record
def settings_record(q: Quantized, settings: Settings, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """What the container's settings JSON holds: decoding parameters, the settings used and ``extra``."""
    return {"params": q.params, "settings": asdict(settings), **q.info, **(extra or {})}

