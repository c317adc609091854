"""``compress``: a scene in, an .sfz file's bytes and its measured fidelity out; presets as fidelity targets.

A preset is a fidelity target, not a set of bit depths: the encoder searches the quality knob for the smallest
file whose decoded scene reaches the preset's PSNR and LPIPS on ``compare``'s default views (8 orbit views,
640x480, framed on the original). What a target costs then follows from the scene itself: its extent and
splat sizes set the position grid, its significance the per-splat precision.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from torch import Tensor

from ..camera import Camera
from ..splats import Splats
from . import codec, container
from .result import CompressResult, fidelity_cameras, measure_fidelity
from .search import Fidelity, Probe, mean_lpips, mean_psnr, render_all, search_quality


@dataclass(frozen=True)
class Preset:
    """A fidelity target: mean PSNR (dB) and mean LPIPS of the decoded scene against the original."""

    psnr: float
    lpips: float
    start: float  # first quality the search tries (where validation scenes met the target)
    merge_fractions: tuple[float, ...] = ()  # also searched: the scene merged to these fractions of its splats
    finetune: int = 0  # fine-tuning steps when the caller gives none


# small and balanced sit half a dB (and a tenth in LPIPS) inside the bars (38 dB / 0.02, 45 dB / 0.005),
# so that the same scene measured with other views than compare's defaults still clears them; high sits
# 1.6 dB above the best fidelity splat-transform's SOG reached on a validation scene (60.4 dB, the example
# scene; 43-46 dB on the capture-like ones). The starts are where validation scenes met each target
# (docs/COMPRESSION.md).
# small also tries the scene merged first (lod.decimate) to 55% and 25% of its splats and keeps the smallest
# file: at its target one of them was smaller than pruning alone on every validation scene, by 3% to 41%
# (`python benchmarks/codec_design.py premerge`, docs/compression/design_premerge.md).
# small also fine-tunes the file it found and then tries lower qualities (_finetuned): where PSNR binds, fine-tuning
# bought 1.8 dB at small's rate, and going lower while the target held made the file 19% smaller on temple_tile
# (`python benchmarks/codec_design.py tuned`, docs/compression/design_tuned.md and COMPRESSION.md); the default
# preset does not (its speed bar is without fine-tuning). 400 steps rather than 200: on the two validation tiles where
# PSNR binds, 0.6% and 4.0% smaller files for 1.6x the time (`python benchmarks/codec_design.py pipeline --finetunes
# 400 200`, docs/compression/design_finetune_loss.md).
SMALL_FINETUNE = 400
PRESETS = {
    "small": Preset(psnr=38.5, lpips=0.018, start=-3.5, merge_fractions=(0.55, 0.25), finetune=SMALL_FINETUNE),
    "balanced": Preset(psnr=45.5, lpips=0.0045, start=-2.0),
    "high": Preset(psnr=62.0, lpips=0.001, start=0.0),
}
DEFAULT_PRESET = "balanced"
PRUNE_OFFSET_STEP = 0.75  # the pruning offsets the search tries (codec.quantize), in 0.5 log2 units
MAX_PRUNE_STEPS = 5  # the best offset reached +-2.25 (3 steps) on two validation scenes: room beyond it
SCREEN_TOLERANCE = 0.2  # each pruning offset's quality is bracketed to this while screening
# fine-tuning: how much lower a quality it tries (_headroom)
DEFAULT_PSNR_SLOPE = 6.0  # dB per quality unit: each unit halves every step
MIN_HEADROOM = 0.05  # below this, a lower quality is not worth another fine-tuning
MAX_HEADROOM = 1.0
# fine-tunings per compression: the searched quality, then up to five lower ones. 6 rather than 4: on the four
# validation tiles the ladder had used all 4, and with 6 one of them (temple_tile) went 4.3% smaller while the
# others stopped where they were (docs/compression/design_ladder.md)
MAX_FINETUNES = 6


def _encode(q: codec.Quantized, analysis: codec.Analysis, extra: dict[str, Any]) -> tuple[bytes, dict[str, int]]:
    streams = codec.to_streams(q)
    data = container.to_bytes(len(q), q.sh_degree, "quantized", codec.settings_record(q, analysis.settings, extra),
                              streams)
    return data, {name: len(b) for name, b in streams}


def compress(
    splats: Splats,
    preset: str | None = DEFAULT_PRESET,
    target_psnr: float | None = None,
    max_lpips: float | None = None,
    quality: float | None = None,
    finetune: int | None = None,
    cameras: Sequence[Camera] = (),
    settings: codec.Settings = codec.Settings(),
    codec_name: str = "quantized",
    measure: bool = True,
    on_stage: Callable[[str], None] | None = None,
) -> CompressResult:
    """Encode ``splats`` as an .sfz file.

    The quality comes from, in order: ``quality`` (fixed, no search), ``target_psnr`` (with ``max_lpips`` if
    given), or ``preset``'s target. Fidelity is always measured against ``splats`` on compare's default views.

    With ``finetune`` steps and a target, the search runs without fine-tuning (fast), then the scene is
    fine-tuned at the searched quality and at lower ones while they still meet the target (:func:`_finetuned`).

    Args:
        finetune: self-distillation steps (:mod:`~splatfield.compress.finetune`); None: the preset's (0 but for
            small) when the preset is the target, else 0.
        cameras: extra views for significance and fine-tuning (e.g. the capture's), beside the orbit views.
        codec_name: "quantized", or "latent" (:mod:`~splatfield.compress.latent`; fixed quality, no search).
        measure: compute the fidelity of a fixed-quality encoding (a target search measures anyway).
        on_stage: called with the name of each stage as it starts (progress).
    """
    if codec_name not in ("quantized", "latent"):
        raise ValueError(f"unknown codec {codec_name!r}; use quantized or latent")
    if finetune is not None and finetune < 0:
        raise ValueError(f"--finetune must be >= 0 steps, got {finetune}")
    if codec_name == "latent":
        from .latent import compress_latent

        return compress_latent(splats, quality=0.0 if quality is None else quality, measure=measure,
                               on_stage=on_stage)
    if preset is not None and preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")
    if target_psnr is not None and not 0 < target_psnr <= 100:
        raise ValueError(f"target PSNR must be in (0, 100] dB, got {target_psnr}")
    stage = on_stage or (lambda _: None)
    seconds: dict[str, float] = {}
    t = time.perf_counter()
    stage("significance")
    analysis = codec.analyse(splats, settings, cameras)
    seconds["analyse"] = time.perf_counter() - t

    chosen = PRESETS[preset or DEFAULT_PRESET]
    if finetune is None:
        finetune = chosen.finetune if target_psnr is None and quality is None else 0
    target = None if quality is not None else (target_psnr if target_psnr is not None else chosen.psnr)
    lpips_bound = max_lpips if target_psnr is not None else (None if quality is not None else chosen.lpips)
    extra: dict[str, Any] = {"preset": preset if target_psnr is None and quality is None else None,
                             "target_psnr": target, "max_lpips": lpips_bound}
    fid = Fidelity([], [])
    searched: list[Probe] = []  # the probes of the search whose result is kept
    images = None
    cache: dict[float, codec.Quantized] = {}
    prune_offset = 0.0

    def decode_at(q: float) -> Splats:
        cache[q] = codec.quantize(analysis, q, prune_offset)
        return codec.dequantize(cache[q])

    if target is not None or measure:
        t = time.perf_counter()
        stage("rendering the original")
        fid = Fidelity(fidelity_cameras(splats), render_all(splats, fidelity_cameras(splats)))
        seconds["reference renders"] = time.perf_counter() - t
    t = time.perf_counter()
    if target is not None:
        stage("searching the quality")
        start = chosen.start if target_psnr is None else _start_for(target)
        prune_offset, quality, images, cache = _search(analysis, fid, target, lpips_bound, start, stage)
        searched = fid.probes[:]
        for fraction in chosen.merge_fractions if target_psnr is None else ():
            before = len(fid.probes)
            found = _merged_search(splats, fraction, settings, cameras, fid, target, lpips_bound, start, stage)
            if found is not None and _size(found[4][found[2]]) < _size(cache[quality]):
                analysis, prune_offset, quality, images, cache = found
                extra["merged_to"] = fraction
                searched = fid.probes[before:]
        seconds["search"] = time.perf_counter() - t
    else:
        assert quality is not None
        decode_at(quality)
    q = cache[quality]
    if finetune:
        q, quality, images = _finetuned(q, quality, prune_offset, finetune, analysis, splats, cameras, fid,
                                        searched, target, lpips_bound, images, cache, stage, seconds)
    decoded = codec.dequantize(q)
    t = time.perf_counter()
    stage("entropy coding")
    data, stream_bytes = _encode(q, analysis, extra)
    seconds["entropy coding"] = time.perf_counter() - t
    result = CompressResult(data, decoded, quality, len(splats), q.sh_degree, probes=fid.probes,
                            record=codec.settings_record(q, analysis.settings, extra), stream_bytes=stream_bytes,
                            seconds=seconds)
    if fid.cameras:
        t = time.perf_counter()
        stage("measuring fidelity")
        measure_fidelity(result, fid, images)
        seconds["fidelity"] = time.perf_counter() - t
    return result


def _search(analysis: codec.Analysis, fid: Fidelity, target: float, lpips_bound: float | None, start: float,
            stage: Callable[[str], None]) -> tuple[float, float, list[Tensor], dict[float, codec.Quantized]]:
    """The smallest encoding that meets the target, over qualities and pruning offsets.

    Screening first: on every other view of ``fid``, PSNR only, each pruning offset's quality is bracketed to
    SCREEN_TOLERANCE (:func:`search_quality`) and the file size there compared; offsets are tried from 0 in
    steps of PRUNE_OFFSET_STEP, downwards (more pruning) while that shrinks the file, else upwards, at most
    MAX_PRUNE_STEPS steps. Then the quality is searched at the best offset on all views with both bounds, from
    the screened quality. On the validation scenes the best offset lay anywhere in [-1.5, +1.5] and saved up
    to half the bytes of a fixed threshold (``python benchmarks/codec_design.py prune``).

    Returns:
        (offset, quality, the renders at them, the quantised scenes of that offset's search by quality).
    """
    def decoder(offset: float, cache: dict[float, codec.Quantized]) -> Callable[[float], Splats]:
        def decode_at(q: float) -> Splats:
            cache[q] = codec.quantize(analysis, q, offset)
            return codec.dequantize(cache[q])
        return decode_at

    offset, first = 0.0, start
    if analysis.significance is not None and analysis.settings.prune and len(fid.cameras) > 1:
        screen = Fidelity(fid.cameras[::2], fid.reference[::2])
        screened: dict[float, tuple[int, float]] = {}  # offset -> (bytes at its screened quality, the quality)

        def at(o: float, begin: float) -> int | None:
            stage(f"screening pruning offset {o:+g}")
            cache: dict[float, codec.Quantized] = {}
            before = len(screen.probes)
            quality, _ = search_quality(decoder(o, cache), screen, target, start=begin, tolerance=SCREEN_TOLERANCE)
            probes = screen.probes[before:]
            for p in probes:
                p.prune_offset, p.screening = o, True
            if not any(p.passed and p.quality == quality for p in probes):
                return None
            screened[o] = (sum(len(b) for _, b in codec.to_streams(cache[quality])), quality)
            return screened[o][0]

        base = at(0.0, start)
        if base is not None:
            for direction in (-1.0, 1.0):
                best, o = base, 0.0
                for _ in range(MAX_PRUNE_STEPS):
                    size = at(o + direction * PRUNE_OFFSET_STEP, screened[o][1])
                    if size is None or size >= best:
                        break
                    best, o = size, o + direction * PRUNE_OFFSET_STEP
                if o != 0.0:  # it improved in this direction: the other one is not tried
                    break
            offset = min(screened, key=lambda k: screened[k][0])
            first = screened[offset][1]
        fid.probes.extend(screen.probes)
    stage(f"searching the quality (pruning offset {offset:+g})")
    cache: dict[float, codec.Quantized] = {}
    before = len(fid.probes)
    quality, images = search_quality(decoder(offset, cache), fid, target, lpips_bound, start=first)
    for p in fid.probes[before:]:
        p.prune_offset = offset
    return offset, quality, images, cache


def _size(q: codec.Quantized) -> int:
    """Bytes of ``q``'s streams (the container's few header bytes aside)."""
    return sum(len(b) for _, b in codec.to_streams(q))


def _merged_search(splats: Splats, fraction: float, settings: codec.Settings, cameras: Sequence[Camera],
                   fid: Fidelity, target: float, lpips_bound: float | None, start: float,
                   stage: Callable[[str], None]):
    """:func:`_search` on ``splats`` merged to ``fraction`` of its splats, fidelity still against the original
    (``fid``); (analysis, offset, quality, renders, cache), or None when the search found nothing that meets
    the target."""
    from ..lod.decimate import decimate

    n = int(round(fraction * len(splats)))
    if n < 1 or n >= len(splats):
        return None
    stage(f"merging to {fraction:.0%} of the splats")
    analysis = codec.analyse(decimate(splats, n, cameras=cameras), settings, cameras)
    before = len(fid.probes)
    offset, quality, images, cache = _search(analysis, fid, target, lpips_bound, start, stage)
    if not any(p.passed and not p.screening and p.quality == quality for p in fid.probes[before:]):
        return None
    return analysis, offset, quality, images, cache


def _finetuned(q, quality, prune_offset, steps, analysis, splats, cameras, fid, searched, target, lpips_bound, images,
               cache, stage, seconds):
    """The fine-tuning strategy of :func:`compress`; returns (quantized, quality, its renders or None).

    The searched quality is fine-tuned first. What it gains over the target, divided by how fast fidelity falls
    with the quality (:func:`_headroom`), is how much lower a fine-tuned scene could go; that quality is
    fine-tuned next. While it meets the target, the headroom is estimated again from the fine-tuned
    measurements and the next lower quality tried; once one misses, the qualities between the lowest that met
    it and the highest that missed are bisected; at most MAX_FINETUNES fine-tunings in all. The lowest quality
    that meets the target is kept; without one, the scene fine-tuned at the searched quality is kept if it
    measures better than not fine-tuning."""
    from .finetune import finetune, training_cameras

    t = time.perf_counter()
    stage("rendering fine-tuning targets")
    targets = render_all(splats, training_cameras(splats, cameras))

    def tuned_at(qual: float):
        stage(f"fine-tuning at quality {qual:.2f}")
        start = cache[qual] if qual in cache else codec.quantize(analysis, qual, prune_offset)
        return finetune(start, steps, splats, cameras, targets)

    def measured(tuned, qual: float):
        imgs = render_all(codec.dequantize(tuned), fid.cameras)
        psnr = mean_psnr(imgs, fid.reference)
        lp = mean_lpips(imgs, fid.reference) if lpips_bound is not None else None
        ok = psnr >= target and (lp is None or lp <= lpips_bound)
        fid.probes.append(Probe(qual, psnr, lp, ok, finetuned=True, prune_offset=prune_offset, bytes=_size(tuned)))
        return imgs, psnr, lp, ok

    try:
        if target is None:
            return tuned_at(quality), quality, None
        tuned = tuned_at(quality)
        imgs, psnr, lp, ok = measured(tuned, quality)
        kept = (tuned, quality, imgs) if ok and psnr >= mean_psnr(images, fid.reference) else (q, quality, images)
        if not ok:
            return kept
        searched = [p for p in searched if not p.screening]
        passed, missed = quality, None
        headroom = _headroom(searched, quality, psnr, lp, target, lpips_bound)
        for _ in range(MAX_FINETUNES - 1):
            lower = passed - headroom if missed is None else (passed + missed) / 2
            if passed - lower < MIN_HEADROOM:
                break
            tuned = tuned_at(lower)
            imgs, psnr, lp, ok = measured(tuned, lower)
            if not ok:
                missed = lower
                continue
            passed, kept = lower, (tuned, lower, imgs)
            if missed is None:
                tuned_probes = [p for p in fid.probes if p.finetuned]
                headroom = _headroom(tuned_probes, lower, psnr, lp, target, lpips_bound)
        return kept
    finally:
        seconds["finetune"] = time.perf_counter() - t


def _headroom(probes: Sequence[Probe], quality: float, psnr: float, lpips: float | None, target: float,
              lpips_bound: float | None) -> float:
    """How much lower than ``quality`` a scene measured at (``psnr``, ``lpips``) there could still meet the
    target: its margins over the bounds divided by the slopes of PSNR and of log LPIPS over the quality,
    fitted to the search's ``probes`` within one quality unit of ``quality`` (DEFAULT_PSNR_SLOPE where they
    are too few or flat), at most MAX_HEADROOM."""
    near = [p for p in probes if abs(p.quality - quality) <= 1.0]

    def slope(points: list[tuple[float, float]]) -> float | None:
        if len({x for x, _ in points}) < 2:
            return None
        x, y = np.array(points).T
        return float(np.polyfit(x, y, 1)[0])

    psnr_slope = slope([(p.quality, p.psnr) for p in near])
    room = (psnr - target) / (psnr_slope if psnr_slope is not None and psnr_slope > 1.0 else DEFAULT_PSNR_SLOPE)
    if lpips_bound is not None and lpips is not None and lpips > 0:
        log_slope = slope([(p.quality, math.log(p.lpips)) for p in near if p.lpips is not None and p.lpips > 0])
        if log_slope is not None and log_slope < 0:
            room = min(room, math.log(lpips_bound / lpips) / -log_slope)
    return float(np.clip(room, 0.0, MAX_HEADROOM))


def _start_for(target_psnr: float) -> float:
    """First quality for an arbitrary target: interpolated between the presets' starts."""
    pts = sorted((p.psnr, p.start) for p in PRESETS.values())
    (p0, s0), (p1, s1) = (pts[0], pts[1]) if target_psnr < pts[1][0] else (pts[-2], pts[-1])
    return s0 + (target_psnr - p0) * (s1 - s0) / (p1 - p0)


def decode(path: str) -> Splats:
    """Decode an .sfz file stream by stream (bounded memory: one stream and the output at a time).

    Raises:
        SplatFormatError: not an .sfz file, truncated, or a stream that is corrupt (each named).
    """
    from .latent import from_reader

    with container.SfzReader(path) as reader:
        if reader.header.codec == "latent":
            return from_reader(reader)
        return codec.dequantize(codec.from_streams(reader))


def write(result: CompressResult, path: str) -> None:
    """Write an encoded scene atomically."""
    from .._atomic import atomic_write

    with atomic_write(path) as f:
        f.write(result.data)
