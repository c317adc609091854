"""Fine-tuning through the renderer improves the quantised scene's fidelity on a small validation scene."""

from __future__ import annotations

from _scenes import TINY_SETTINGS, surface_scene

import splatfield as sf
from splatfield.compress import codec, finetune
from splatfield.compress.search import mean_psnr, render_all


def test_finetune_improves_psnr_and_stays_decodable(tmp_path, monkeypatch):
    monkeypatch.setattr(finetune, "WIDTH", 128)
    monkeypatch.setattr(finetune, "HEIGHT", 96)
    monkeypatch.setattr(finetune, "VIEWS", 12)
    s = surface_scene(800, 0, seed=3)
    a = codec.analyse(s, codec.Settings(**TINY_SETTINGS))
    q = codec.quantize(a, -5.0)  # coarse: room to improve
    cams = sf.orbit_cameras(s, 4, 128, 96)  # compare's kind of views, not the training ones
    ref = render_all(s, cams)
    before = mean_psnr(render_all(codec.dequantize(q), cams), ref)
    tuned = finetune.finetune(q, 100, s)
    after = mean_psnr(render_all(codec.dequantize(tuned), cams), ref)
    assert after > before + 0.5
    # the tuned integers make a valid file that decodes to exactly the scene that was measured
    from splatfield.compress import container

    container.write(tmp_path / "t.sfz", len(tuned), tuned.sh_degree, "quantized",
                    codec.settings_record(tuned, a.settings), codec.to_streams(tuned))
    assert sf.load(tmp_path / "t.sfz") == codec.dequantize(tuned)
    assert finetune.finetune(q, 0, s) is q
