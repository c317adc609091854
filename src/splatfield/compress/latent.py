"""The latent variant of .sfz (``--codec latent``): each Gaussian as its quantised centre, log-size and SF-VAE
latent, decoded by the shipped SF-VAE (splatfield.vae).

Streams: ``latent_log_size`` (uniform steps, entropy coded), ``latent_positions`` (the Morton-ordered position
stream of :mod:`~splatfield.compress.positions`, the precision of each splat following its size) and
``latent_z`` (32 values per Gaussian, uniform steps, one model per latent dimension). The network runs in
float32 on both sides, so a file decodes to the same scene on any machine.

Its fidelity is bounded by the SF-VAE's own reconstruction (docs/VAE.md), far below what the quantised codec
reaches: docs/COMPRESSION.md places it on the same rate-distortion plot.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from ..errors import SplatFormatError
from ..splats import Splats
from . import container, positions
from .codec import SIZE_QUANTILE, STEP_POSITION, _decode
from .entropy import decode_ints, encode_ints
from .quantize import dequantize, quantize

STEP_Z = 1 / 16  # latent units at quality 0 (the latents are about unit-variance)
STEP_LOG_SIZE = 1 / 64
MODELS = {0: "sfvae-sh0", 3: "sfvae-sh3"}


def _model(name: str):
    from ..vae import load

    return load(name, precision="float32")


def _p(log_size_k: np.ndarray, params: dict[str, Any]) -> np.ndarray:
    size = log_size_k.astype(np.float64) * params["step_log_size"]
    return np.clip(np.floor((size - params["small_log_size"]) / math.log(2)), 0, 30).astype(np.int64)


def encode_latent(splats: Splats, quality: float) -> tuple[list[tuple[str, bytes]], dict[str, Any], int]:
    """The latent streams of ``splats`` at ``quality``, the decoding parameters and the count."""
    model_name = MODELS[3 if splats.sh_degree > 0 else 0]
    codec = _model(model_name)
    lat = codec.encode(splats.detach().to("cpu", torch.float32))
    f = 2.0 ** -quality
    log_size = lat.log_size.numpy().astype(np.float64)
    small = float(np.quantile(log_size, SIZE_QUANTILE)) if len(log_size) else 0.0
    params = {"quality": float(quality), "model": model_name, "model_id": codec.model_id,
              "step_log_size": STEP_LOG_SIZE * f, "step_z": STEP_Z * f, "small_log_size": small,
              "sh_degree": codec.sh_degree}
    ls_k = quantize(log_size, params["step_log_size"])
    p = _p(ls_k, params)
    means = lat.centers.numpy().astype(np.float64)
    origin = means.min(0) if len(means) else np.zeros(3)
    params["origin"] = [float(v) for v in origin]
    params["position_step"] = STEP_POSITION * math.exp(small) * f
    cells = positions.grid_coords(means, origin, params["position_step"], p)
    bits = positions.choose_cell_bits(cells, p)
    order = positions.morton_order(cells, p, bits)
    z_k = quantize(lat.z.numpy(), params["step_z"])[order]
    d = z_k.shape[1]
    streams = [
        ("latent_log_size", encode_ints(ls_k[order])),
        ("latent_positions", positions.encode(cells[order], p[order], bits)),
        ("latent_z", encode_ints(z_k, np.tile(np.arange(d), len(z_k)), d)),
    ]
    params["latent_dim"] = d
    return streams, params, len(order)


def from_reader(reader: container.SfzReader) -> Splats:
    """Decode the latent streams of an open .sfz file."""
    from ..vae.codec import Latents

    h = reader.header
    pr = h.settings.get("params", {})
    try:
        n, d = h.count, int(pr["latent_dim"])
        model = _model(str(pr["model"]))
    except (KeyError, TypeError, ValueError, FileNotFoundError) as e:
        raise SplatFormatError(f"{reader.path}: the settings do not name a usable latent model ({e})") from None
    if model.model_id != pr.get("model_id"):
        raise SplatFormatError(f"{reader.path}: written with model {pr.get('model_id')!r}, this splatfield ships "
                               f"{model.model_id!r}")
    ls_k = _decode(reader, "latent_log_size", lambda b: decode_ints(b, n))
    p = _p(ls_k, pr)
    cells, _ = _decode(reader, "latent_positions", lambda b: positions.decode(b, p))
    z_k = _decode(reader, "latent_z", lambda b: decode_ints(b, n * d, np.tile(np.arange(d), n), d).reshape(n, d))
    means = positions.grid_centres(cells, np.asarray(pr["origin"], dtype=np.float64), pr["position_step"], p)
    lat = Latents(torch.from_numpy(means).float(), torch.from_numpy(dequantize(ls_k, pr["step_log_size"])).float(),
                  torch.from_numpy(dequantize(z_k, pr["step_z"])).float(), model.sh_degree, model.model_id)
    return model.decode(lat)


def compress_latent(splats: Splats, quality: float = 0.0, measure: bool = True,
                    on_stage: Callable[[str], None] | None = None):
    """A :class:`~splatfield.compress.pipeline.CompressResult` for the latent codec at ``quality``."""
    from .result import CompressResult, fidelity_cameras, measure_fidelity
    from .search import Fidelity, render_all

    stage = on_stage or (lambda _: None)
    t = time.perf_counter()
    stage("encoding latents")
    streams, params, count = encode_latent(splats, quality)
    record = {"params": params, "codec": "latent"}
    data = container.to_bytes(count, params["sh_degree"], "latent", record, streams)
    seconds = {"encode": time.perf_counter() - t}
    t = time.perf_counter()
    stage("decoding latents")
    import tempfile

    with tempfile.NamedTemporaryFile(suffix=".sfz") as f:  # decode what the file holds, through the reader
        f.write(data)
        f.flush()
        with container.SfzReader(f.name) as reader:
            decoded = from_reader(reader)
    seconds["decode"] = time.perf_counter() - t
    result = CompressResult(data, decoded, quality, len(splats), params["sh_degree"], record=record,
                            stream_bytes={name: len(b) for name, b in streams}, seconds=seconds)
    if measure:
        stage("measuring fidelity")
        cams = fidelity_cameras(splats)
        measure_fidelity(result, Fidelity(cams, render_all(splats, cams)))
    return result
