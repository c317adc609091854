"""How well reconstructed Gaussians keep their SH colour: R^2 of the coefficients, band by band.

Convention: ``sh`` is (N, K, 3) as in :class:`splatfield.Splats` (index 0 DC, then band 1 (3 terms),
band 2 (5), band 3 (7)). Per band b, over the N splats, the band's coefficients and the 3 channels:

    R^2_b = 1 - sum (pred - true)^2 / sum (true - mean_n true)^2

with the mean taken per coefficient and channel over the splats. Perfect reconstruction gives 1,
predicting every splat's coefficients as their mean over the splats gives exactly 0, and any worse
prediction (e.g. zeros where the coefficients are not centred on zero) is negative. Because the real SH
basis is orthonormal, 1 - R^2_b is the squared colour error over the sphere of band b, relative to how much
band b's colour varies between splats.
"""

from __future__ import annotations

from torch import Tensor

from ..sh import MAX_SH_DEGREE, sh_degree_from_coeffs

# name -> (first, last + 1) coefficient index
SH_BAND_SLICES = {"dc": (0, 1), "b1": (1, 4), "b2": (4, 9), "b3": (9, 16), "rest": (1, 16)}


def r2_score(pred: Tensor, true: Tensor) -> float:
    """R^2 of (N, ...) predictions against (N, ...) truths, centred per entry over the N rows (NaN: no spread)."""
    true = true.double()
    err = (pred.double() - true).pow(2).sum()
    spread = (true - true.mean(0, keepdim=True)).pow(2).sum()
    return float(1.0 - err / spread) if spread > 0 else float("nan")


def sh_band_r2(pred_sh: Tensor, true_sh: Tensor) -> dict[str, float]:
    """R^2 of each SH band of ``pred_sh`` against ``true_sh`` (both (N, K, 3)), see the module doc.

    Returns ``{"dc": ..., "b1": ..., "b2": ..., "b3": ..., "rest": ...}`` for the bands both have
    ("rest" pools bands 1..degree); a band without spread in ``true_sh`` (e.g. all zeros) gives NaN.
    """
    if pred_sh.ndim != 3 or pred_sh.shape[-1] != 3 or true_sh.ndim != 3 or true_sh.shape[0] != pred_sh.shape[0]:
        raise ValueError(f"SH must be (N, K, 3) of the same N, got {tuple(pred_sh.shape)} and {tuple(true_sh.shape)}")
    degree = min(sh_degree_from_coeffs(pred_sh.shape[1]), sh_degree_from_coeffs(true_sh.shape[1]), MAX_SH_DEGREE)
    out = {}
    for name, (lo, hi) in SH_BAND_SLICES.items():
        hi = min(hi, (degree + 1) ** 2)
        if lo < hi:
            out[name] = r2_score(pred_sh[:, lo:hi], true_sh[:, lo:hi])
    return out


__all__ = ["SH_BAND_SLICES", "r2_score", "sh_band_r2"]
