"""The quantised codec: decoded file == the encoder's prediction, bit for bit; error bounds per attribute;
pruning and levels follow significance."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _scenes import TINY_SETTINGS

import splatfield as sf
from splatfield.compress import codec, container
from splatfield.compress.pipeline import compress
from splatfield.compress.result import ply_bytes
from splatfield.errors import SplatFormatError
from splatfield.geometry import quat_to_rotmat


def _file(q: codec.Quantized, analysis: codec.Analysis, path) -> None:
    container.write(path, len(q), q.sh_degree, "quantized", codec.settings_record(q, analysis.settings),
                    codec.to_streams(q))


@pytest.mark.parametrize("fixture", ["scene", "scene_sh3"])
@pytest.mark.parametrize("quality", [-3.0, 0.5])
def test_decoded_file_equals_the_prediction_bit_for_bit(request, tmp_path, fixture, quality):
    s = request.getfixturevalue(fixture)
    a = codec.analyse(s, codec.Settings(**TINY_SETTINGS))
    q = codec.quantize(a, quality)
    _file(q, a, tmp_path / "x.sfz")
    decoded = sf.load(tmp_path / "x.sfz")
    assert decoded == codec.dequantize(q)
    assert 0 < len(decoded) <= len(s)


def test_sf_save_and_load_round_trip(tmp_path, scene):
    sf.save(scene, tmp_path / "x.sfz", quality=0.0, settings=codec.Settings(**TINY_SETTINGS))
    info = sf.io.file_info(tmp_path / "x.sfz")
    assert info.format == "sfz" and info.sh_degree == 0
    assert sf.io.detect_format(tmp_path / "x.sfz") == "sfz"
    back = sf.load(tmp_path / "x.sfz")
    assert len(back) == info.count


def test_errors_are_bounded_by_the_steps_without_pruning(scene):
    a = codec.analyse(scene, codec.Settings(prune=False, levels=1, sh_refit=False))
    q = codec.quantize(a, 0.0)
    d = codec.dequantize(q)
    o = a.splats[torch.from_numpy(q.source)]
    st = q.params["step"]
    assert len(d) == len(scene)  # nothing pruned, nothing invisible in this scene
    p = codec.position_levels(q.scales, q.levels, q.params)
    pos_step = q.params["position_step"] * 2.0 ** p
    assert (np.abs(d.means.double().numpy() - o.means.numpy()) <= pos_step[:, None] / 2 + 1e-6).all()
    assert float((d.log_scales.double() - o.log_scales.clamp_min(q.params["thin_floor"])).abs().max()) \
        <= st["log_scale"] / 2 + 1e-6
    assert float(((d.sh[:, 0].double() - o.sh[:, 0]) * sf.sh.C0).abs().max()) <= st["color"] / 2 + 1e-6
    assert float((d.opacities.double().log() - o.opacities.log()).abs().max()) <= st["log_opacity"] / 2 + 1e-5
    # rotations: same ellipsoid axes within about one step of angle
    r0, r1 = quat_to_rotmat(o.quats), quat_to_rotmat(d.quats.double())
    cos = (r0 * r1).sum(1).clamp(-1, 1)  # per axis
    assert float(torch.arccos(cos).max()) < 4 * st["rotation"]


def test_higher_quality_is_larger_and_closer(scene):
    a = codec.analyse(scene, codec.Settings(**TINY_SETTINGS))
    cam = sf.orbit_cameras(scene, 1, 160, 120)[0]
    ref = sf.render(scene, cam).rgb.clamp(0, 1)
    sizes, errors = [], []
    for quality in (-3.0, -1.0, 1.0):
        q = codec.quantize(a, quality)
        sizes.append(sum(len(b) for _, b in codec.to_streams(q)))
        errors.append(float((sf.render(codec.dequantize(q), cam).rgb.clamp(0, 1) - ref).pow(2).mean()))
    assert sizes[0] < sizes[1] < sizes[2]
    assert errors[0] > errors[1] > errors[2]


def test_levels_follow_significance(scene):
    a = codec.analyse(scene, codec.Settings(prune=False, **TINY_SETTINGS))
    q = codec.quantize(a, 0.0)
    w = codec.error_weights(a)[q.source]
    ref = np.quantile(codec.error_weights(a)[codec.error_weights(a) > 0], codec.IMPORTANCE_QUANTILE)
    with np.errstate(divide="ignore"):
        expected = np.clip(np.floor(0.5 * np.log2(ref / w)), 0, a.settings.levels - 1)
    np.testing.assert_array_equal(q.levels, expected)
    assert q.levels.min() == 0 and q.levels.max() > 0


def test_a_stream_that_decodes_to_garbage_is_named(tmp_path, scene):
    a = codec.analyse(scene, codec.Settings(**TINY_SETTINGS))
    q = codec.quantize(a, 0.0)
    streams = codec.to_streams(q)
    # a valid container whose "colors" stream holds bytes of another stream
    bad = [(name, data if name != "colors" else dict(streams)["levels"]) for name, data in streams]
    container.write(tmp_path / "x.sfz", len(q), q.sh_degree, "quantized", codec.settings_record(q, a.settings), bad)
    with pytest.raises(SplatFormatError, match="stream 'colors' cannot be decoded"):
        sf.load(tmp_path / "x.sfz")


def test_compress_reports_sizes(scene):
    r = compress(scene, quality=0.0, settings=codec.Settings(**TINY_SETTINGS), measure=False)
    s = r.summary()
    assert s["bytes"] == len(r.data) and s["psnr"] is None
    assert s["ply_bytes"] == ply_bytes(len(scene), 0)
    assert s["ratio_vs_ply"] == pytest.approx(s["ply_bytes"] / s["bytes"])
    assert sum(s["streams"].values()) < s["bytes"]  # the header and settings on top


def test_sh_codebooks_round_trip_and_follow_the_size_rule(tmp_path, scene_sh3):
    a = codec.analyse(scene_sh3, codec.Settings(sh_vq=True, **TINY_SETTINGS))
    q = codec.quantize(a, 0.0)
    assert q.sh_codebooks is not None and "sh" not in dict(codec.to_streams(q))
    for b, book in enumerate(q.sh_codebooks, start=1):
        n_b = int((q.sh_degrees >= b).sum())
        expected = int(np.clip(2 ** round(np.log2(max(n_b / codec.VQ_ROWS_PER_ENTRY, 1))), codec.VQ_MIN, codec.VQ_MAX))
        assert book.shape == (min(expected, n_b), 2 * b + 1, 3)
        assert ((q.sh_labels[:, b - 1] >= 0) == (q.sh_degrees >= b)).all()
    np.testing.assert_array_equal(q.sh, codec.gather_sh(q.sh_labels, q.sh_codebooks, q.sh_degree))
    _file(q, a, tmp_path / "vq.sfz")
    assert sf.load(tmp_path / "vq.sfz") == codec.dequantize(q)
