"""The latent variant: SF-VAE latents in an .sfz file decode to what the encoder measured."""

from __future__ import annotations

import pytest
from _scenes import surface_scene

import splatfield as sf
from splatfield.compress import container
from splatfield.compress.latent import compress_latent
from splatfield.errors import SplatFormatError


def test_latent_file_decodes_to_the_measured_scene(tmp_path):
    s = surface_scene(300, 0, seed=5)
    r = compress_latent(s, quality=0.0, measure=False)
    (tmp_path / "l.sfz").write_bytes(r.data)
    h = container.read_header_of(tmp_path / "l.sfz")
    assert h.codec == "latent" and h.stream_names == ("latent_log_size", "latent_positions", "latent_z")
    back = sf.load(tmp_path / "l.sfz")
    assert back == r.decoded and len(back) == len(s)
    coarse = compress_latent(s, quality=-3.0, measure=False)
    assert len(coarse.data) < len(r.data)


def test_latent_file_naming_an_unknown_model_is_rejected(tmp_path):
    s = surface_scene(50, 0, seed=6)
    r = compress_latent(s, measure=False)
    (tmp_path / "l.sfz").write_bytes(r.data)
    h = container.read_header_of(tmp_path / "l.sfz")
    settings = dict(h.settings)
    settings["params"] = {**settings["params"], "model_id": "another@000000000000"}
    with container.SfzReader(tmp_path / "l.sfz") as reader:
        streams = list(reader.streams())
    container.write(tmp_path / "m.sfz", h.count, h.sh_degree, "latent", settings, streams)
    with pytest.raises(SplatFormatError, match="written with model"):
        sf.load(tmp_path / "m.sfz")
