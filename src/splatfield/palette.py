"""Distinct, saturated colours for categories (cluster labels, plot series): category i gets colour i mod len."""

from __future__ import annotations

PALETTE: tuple[tuple[float, float, float], ...] = (
    (0.90, 0.10, 0.10), (0.10, 0.55, 0.95), (0.15, 0.80, 0.25), (0.95, 0.75, 0.10), (0.65, 0.25, 0.85),
    (0.10, 0.85, 0.85), (0.95, 0.45, 0.70), (0.55, 0.35, 0.15), (0.60, 0.60, 0.60), (0.05, 0.30, 0.25),
)
