"""The preset search over qualities and pruning offsets (pipeline._search) finds the smaller file."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch
from _scenes import TINY_SETTINGS, surface_scene

import splatfield as sf
from splatfield import Splats
from splatfield.compress import codec, finetune, pipeline
from splatfield.compress.search import Fidelity, Probe, mean_psnr, render_all, search_quality


def _with_faint_dust(s: Splats, n: int) -> Splats:
    """``s`` plus ``n`` tiny, nearly transparent splats on the same sheet: they cost bytes and barely show,
    so pruning more of them than the default threshold does is the smaller file at equal fidelity."""
    g = torch.Generator().manual_seed(5)
    rows = torch.randint(0, len(s), (n,), generator=g)
    dust = s[rows]
    dust = dust.replace(means=dust.means + 0.01 * torch.randn(n, 3, generator=g),
                        log_scales=dust.log_scales - 1.0, opacity_logits=torch.full((n,), -4.0))
    return Splats(means=torch.cat([s.means, dust.means]), quats=torch.cat([s.quats, dust.quats]),
                  log_scales=torch.cat([s.log_scales, dust.log_scales]),
                  opacity_logits=torch.cat([s.opacity_logits, dust.opacity_logits]), sh=torch.cat([s.sh, dust.sh]))


def _bytes(q: codec.Quantized) -> int:
    return sum(len(b) for _, b in codec.to_streams(q))


def test_the_search_prunes_more_where_that_is_smaller_at_the_target():
    scene = _with_faint_dust(surface_scene(1200), 1200)
    analysis = codec.analyse(scene, codec.Settings(**TINY_SETTINGS))
    cams = sf.orbit_cameras(scene, 4, 96, 72)
    target = 34.0
    fid = Fidelity(cams, render_all(scene, cams))
    offset, quality, images, cache = pipeline._search(analysis, fid, target, None, 0.0, lambda _: None)
    assert mean_psnr(images, fid.reference) >= target
    assert offset < 0
    chosen = cache[quality]
    assert chosen.info["prune_offset"] == offset
    assert any(p.screening for p in fid.probes) and any(not p.screening for p in fid.probes)

    # against a search at the fixed threshold, on the same views: a smaller file at the same target
    fixed: dict[float, codec.Quantized] = {}

    def decode_at(q: float) -> Splats:
        fixed[q] = codec.quantize(analysis, q)
        return codec.dequantize(fixed[q])

    q0, _ = search_quality(decode_at, Fidelity(cams, fid.reference), target, start=0.0)
    assert len(chosen) < len(fixed[q0])
    assert _bytes(chosen) < _bytes(fixed[q0])


def test_small_keeps_a_merged_scene_where_that_is_the_smaller_file(monkeypatch):
    """The small preset also searches the scene merged to fractions of its splats (lod.decimate), fidelity
    measured against the original; here a merged one is smaller at the target than pruning alone."""
    scene = surface_scene(600)
    settings = codec.Settings(**TINY_SETTINGS)
    merged = pipeline.compress(scene, "small", settings=settings, finetune=0)
    fractions = pipeline.PRESETS["small"].merge_fractions
    monkeypatch.setitem(pipeline.PRESETS, "small", dataclasses.replace(pipeline.PRESETS["small"], merge_fractions=()))
    alone = pipeline.compress(scene, "small", settings=settings, finetune=0)
    target = pipeline.PRESETS["small"]
    assert merged.psnr >= target.psnr and merged.lpips <= target.lpips  # against the original
    fraction = merged.record["merged_to"]
    assert fraction in fractions
    assert len(merged.decoded) <= round(fraction * len(scene))
    assert "merged_to" not in alone.record
    assert len(merged.data) < len(alone.data)


def test_headroom_is_the_margin_over_the_slope_of_the_search():
    probes = [Probe(q, 30.0 + 6.0 * q, 0.01 * 2.0 ** -q, True) for q in (-1.0, -0.5, 0.0, 0.5)]
    # 3 dB over the target at 6 dB per unit; no LPIPS bound
    assert pipeline._headroom(probes, 0.0, 33.0, None, 30.0, None) == pytest.approx(0.5)
    # LPIPS doubles per unit lower: from 0.01 to a bound of 0.012 is log2(1.2) units, tighter than PSNR's 0.5
    assert pipeline._headroom(probes, 0.0, 33.0, 0.01, 30.0, 0.012) == pytest.approx(math.log2(1.2))
    # too few probes: the default slope; never below 0 nor above MAX_HEADROOM
    assert pipeline._headroom([], 0.0, 33.0, None, 30.0, None) == pytest.approx(3.0 / pipeline.DEFAULT_PSNR_SLOPE)
    assert pipeline._headroom(probes, 0.0, 29.0, None, 30.0, None) == 0.0
    assert pipeline._headroom(probes, 0.0, 90.0, None, 30.0, None) == pipeline.MAX_HEADROOM


def test_fine_tuning_buys_a_lower_quality_at_the_same_target(monkeypatch, tmp_path):
    """With fine-tuning, the file is fine-tuned at a quality below the searched one and still meets the target:
    smaller than the file without fine-tuning."""
    monkeypatch.setattr(finetune, "WIDTH", 128)
    monkeypatch.setattr(finetune, "HEIGHT", 96)
    monkeypatch.setattr(finetune, "VIEWS", 12)
    scene = surface_scene(800, 0, seed=3)
    settings = codec.Settings(**TINY_SETTINGS)
    plain = pipeline.compress(scene, target_psnr=36.0, settings=settings)
    tuned = pipeline.compress(scene, target_psnr=36.0, settings=settings, finetune=100)
    assert tuned.psnr >= 36.0
    assert tuned.quality < plain.quality
    assert len(tuned.data) < len(plain.data)
    assert any(p.finetuned and p.passed and p.quality == tuned.quality for p in tuned.probes)
    pipeline.write(tuned, str(tmp_path / "tuned.sfz"))
    assert sf.load(tmp_path / "tuned.sfz") == tuned.decoded
