"""vae.report.evaluate_scenes: per-band SH R^2 beside the scene metrics."""

from __future__ import annotations

import math

from splatfield.example import example_scene
from splatfield.vae.report import evaluate_scenes


def test_report_rows_carry_sh_r2_per_band(tmp_path):
    scene = example_scene(sh_degree=3, seed=0)[::200]  # 200 splats, bands 1-3 on the glossy spheres
    res = evaluate_scenes([(tmp_path / "example.ply", scene)], models=["param-sh3"], views=1, width=40, height=32,
                          field_samples=16, out_dir=tmp_path / "report")
    (row,) = res["rows"]
    assert set(row["sh_r2"]) == {"dc", "b1", "b2", "b3", "rest"}
    assert all(math.isfinite(v) and v <= 1.0 for v in row["sh_r2"].values())
    assert row["sh_r2"]["dc"] > 0.9  # the shipped baseline keeps the DC colour
    text = (tmp_path / "report" / "report.md").read_text()
    assert "SH R^2 bands 1-3" in text and f"{row['sh_r2']['rest']:.3f}" in text
