"""The codec of a trained model: Gaussians <-> latents in bounded-memory chunks, and the latents file."""


from __future__ import annotations

import hashlib
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from .._atomic import atomic_write
from ..errors import LatentsFormatError, LatentsModelError
from ..field import Field, invert, sample
from ..splats import Splats
from .model_file import resolve_model_file
from .models import SFVAE, ParamVAE, count_parameters
from .train import load_model

# Gaussians per chunk of sampling, network and inversion. The float64 fields and the SH-3 inversion hold
# tens of kB per Gaussian while a chunk is in flight: reconstructing a generated 100k-splat SH-3 scene
# (`python benchmarks/bench_scale.py --codec-chunks`, docs/scale/codec_chunks.md) peaked at 1.9-2.9 GB with
# 16384 and 1.0 GB with 4096, at the same speed (38-54 s either way).
DEFAULT_CHUNK = 4096
# Gaussians per network call inside a chunk: the SF-VAE's hidden activations are P * width floats per
# Gaussian (147 kB at P = 144, width 256), so 64 keep them at ~9 MB, near the caches. Measured on this CPU
# (bfloat16, quiet machine): 64 decoded 9,300-11,200 Gaussians/s against 5,900-7,500 at 128 and 3,500 at
# 1024; encoding was equal at 64 and 128. A 16384 call would hold 2.4 GB per layer.
NETWORK_BATCH = 64
PRECISIONS = ("auto", "float32", "bfloat16")


def bf16_matmul_supported() -> bool:
    """Whether this CPU has bfloat16 matrix units (AMX or AVX512-BF16) that torch's CPU kernels use."""
    cpu = getattr(torch, "cpu", None)
    checks = [getattr(cpu, name, None) for name in ("_is_amx_tile_supported", "_is_avx512_bf16_supported")]
    return any(check is not None and check() for check in checks)

ProgressCallback = Callable[[int, int], None]  # (done, total) in Gaussians


@dataclass
class Latents:
    """The embedding of N Gaussians.

    Attributes:
        centers: (N, 3) positions (not encoded: stored beside the latent).
        log_size: (N,) log of the size normalised out before encoding (SF-VAE: the field's; ParamVAE:
            the largest log-scale).
        z: (N, D) latent means.
        sh_degree: SH degree the decoder produces.
        model_id: identity of the model that wrote them (name or file stem, plus a weights hash).
    """

    centers: Tensor
    log_size: Tensor
    z: Tensor
    sh_degree: int
    model_id: str

    def __len__(self) -> int:
        return self.z.shape[0]

    def save(self, path: str | Path) -> None:
        """Write an .npz (float32 arrays + model id), atomically."""
        arrays = {
            "centers": self.centers.detach().cpu().float().numpy(),
            "log_size": self.log_size.detach().cpu().float().numpy(),
            "z": self.z.detach().cpu().float().numpy(),
            "sh_degree": np.array(self.sh_degree, dtype=np.int64),
            "model_id": np.array(self.model_id),
        }
        with atomic_write(path) as f:
            np.savez(f, **arrays)

    @classmethod
    def load(cls, path: str | Path) -> Latents:
        """Read latents written by :meth:`save`.

        Raises:
            LatentsFormatError: the file is not an .npz archive, or lacks an array or holds one of the wrong
                shape or type (the message names the file and each problem).
        """
        with open(path, "rb") as f:  # a missing or unreadable file raises the OS's own error
            if not zipfile.is_zipfile(f):
                raise LatentsFormatError(f"{path}: not a latents file (an .npz archive as `splatfield encode` "
                                         "writes)")
            f.seek(0)  # is_zipfile leaves the file positioned at its end record
            try:
                with np.load(f, allow_pickle=False) as archive:
                    arrays = {name: archive[name] for name in _LATENT_ARRAYS if name in archive.files}
            except (ValueError, OSError, EOFError, zipfile.BadZipFile) as e:
                raise LatentsFormatError(f"{path}: cannot read the latents archive: {e}") from None
        problems = _latent_array_problems(arrays)
        if problems:
            raise LatentsFormatError(f"{path}: not a valid latents file: {'; '.join(problems)}")
        return cls(torch.from_numpy(arrays["centers"]), torch.from_numpy(arrays["log_size"]),
                   torch.from_numpy(arrays["z"]), int(arrays["sh_degree"]), str(arrays["model_id"]))

    def __getitem__(self, index: slice) -> Latents:
        return Latents(self.centers[index], self.log_size[index], self.z[index], self.sh_degree, self.model_id)


# name -> (numpy kinds, dimensions) of each array of a latents file
_LATENT_ARRAYS = {"centers": ("f", 2), "log_size": ("f", 1), "z": ("f", 2), "sh_degree": ("iu", 0),
                  "model_id": ("U", 0)}


def _latent_array_problems(arrays: dict[str, np.ndarray]) -> list[str]:
    """What is wrong with the arrays read from a latents file (empty if nothing)."""
    missing = [name for name in _LATENT_ARRAYS if name not in arrays]
    problems = [f"missing arrays {', '.join(missing)}"] if missing else []
    for name, a in arrays.items():
        kinds, ndim = _LATENT_ARRAYS[name]
        if a.dtype.kind not in kinds or a.ndim != ndim:
            want = {"f": "float", "iu": "integer", "U": "string"}[kinds]
            problems.append(f"{name} is a {a.ndim}-d {a.dtype} array, expected a {ndim}-d {want} one")
    if problems:
        return problems
    n = len(arrays["z"])
    if arrays["centers"].shape != (n, 3) or arrays["log_size"].shape != (n,) or arrays["z"].shape[1] < 1:
        problems.append(f"shapes centers {arrays['centers'].shape}, log_size {arrays['log_size'].shape}, "
                        f"z {arrays['z'].shape} do not agree (expected (N, 3), (N,), (N, D))")
    if not 0 <= int(arrays["sh_degree"]) <= 3:
        problems.append(f"sh_degree is {int(arrays['sh_degree'])}, expected 0-3")
    for name in ("centers", "log_size", "z"):
        bad = int((~np.isfinite(arrays[name])).sum())
        if bad:
            problems.append(f"{name} holds {bad} NaN/Inf values")
    return problems


class VAECodec:
    """Encode / decode Gaussians with a trained model, in bounded-memory chunks, without autograd.

    Args:
        model: an :class:`SFVAE` or :class:`ParamVAE` (put in eval mode).
        model_id: stored in the latents; ``decode`` refuses latents of another model.
        chunk_size: Gaussians per chunk of sampling, network and inversion (the network itself runs on
            ``NETWORK_BATCH`` Gaussians at a time, so memory stays ~ chunk_size * P * 7 floats).
        device: where the network runs (default: the model's device); inputs and outputs stay on the CPU.
        precision: of the network's matrix products: ``"float32"``, ``"bfloat16"`` (autocast; weights and
            the field stay float32 / float64), or ``"auto"``: bfloat16 on GPUs and on CPUs with bfloat16
            matrix units (:func:`bf16_matmul_supported`), else float32. See docs/VAE.md for its accuracy.
    """

    def __init__(self, model: SFVAE | ParamVAE, model_id: str, chunk_size: int = DEFAULT_CHUNK,
                 device: str | torch.device | None = None, precision: str = "auto") -> None:
        if precision not in PRECISIONS:
            raise ValueError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
        self.device = torch.device(device) if device is not None else next(model.parameters()).device
        self.model = model.to(self.device).eval()
        self.model_id = model_id
        self.chunk_size = chunk_size
        if precision == "auto":
            precision = "bfloat16" if self.device.type == "cuda" or bf16_matmul_supported() else "float32"
        self.precision = precision

    def _network(self, fn: Callable, x: Tensor | Field) -> Tensor:
        """``fn`` over ``x`` (rows = Gaussians: a tensor or a field) in NETWORK_BATCH pieces at the codec's
        precision -> float32 CPU."""
        outs = []
        with torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.precision == "bfloat16"):
            for start in range(0, len(x), NETWORK_BATCH):
                outs.append(fn(x[start : start + NETWORK_BATCH].to(self.device)).float().cpu())
        return torch.cat(outs) if outs else fn(x.to(self.device)).float().cpu()

    @property
    def kind(self) -> str:
        return self.model.kind

    @property
    def latent_dim(self) -> int:
        return self.model.latent_dim

    @property
    def sh_degree(self) -> int:
        return self.model.sh_degree

    @property
    def config(self) -> dict:
        return self.model.config

    def __repr__(self) -> str:
        return (f"VAECodec({self.model_id!r}, kind={self.kind}, D={self.latent_dim}, "
                f"sh_degree={self.sh_degree}, params={count_parameters(self.model)})")

    def _chunks(self, n: int, progress: ProgressCallback | None):
        for start in range(0, n, self.chunk_size):
            stop = min(n, start + self.chunk_size)
            yield slice(start, stop)
            if progress is not None:
                progress(stop, n)

    @torch.no_grad()
    def encode(self, splats: Splats, progress: ProgressCallback | None = None) -> Latents:
        """Splats (N) -> Latents; SH is truncated / zero-padded to the model's degree first."""
        splats = splats.to("cpu", torch.float32).with_sh_degree(self.sh_degree)
        centers, log_size, z = [], [], []
        for sl in self._chunks(len(splats), progress):
            part = splats[sl]
            if isinstance(self.model, SFVAE):
                # float64 field (thin splats keep their colours), float32 network input built per network
                # batch (the view-colour channels of a whole chunk would be 4096 x 144 x 45 float64s)
                f = sample(part, n_points=self.model.n_points)
                mu = self._network(lambda fp: self.model.encode(self.model.encoder_input(fp))[0], f)
                centers.append(part.means)
                log_size.append(f.log_size.float())
            else:
                rep, ls = self.model.represent(part)
                mu = self._network(lambda r: self.model.encode(r)[0], rep)
                centers.append(part.means)
                log_size.append(ls)
            z.append(mu)
        if not z:
            return Latents(torch.zeros(0, 3), torch.zeros(0), torch.zeros(0, self.latent_dim), self.sh_degree,
                           self.model_id)
        return Latents(torch.cat(centers), torch.cat(log_size), torch.cat(z), self.sh_degree, self.model_id)

    @torch.no_grad()
    def decode(self, latents: Latents, progress: ProgressCallback | None = None) -> Splats:
        """Latents (N) -> Splats (N) on the CPU (SF-VAE: inversion of the decoded field)."""
        if latents.model_id != self.model_id:
            raise LatentsModelError(f"latents were written by model {latents.model_id!r}, this codec is "
                                    f"{self.model_id!r}: decode them with the model that encoded them")
        if latents.z.shape[1] != self.latent_dim:
            raise LatentsModelError(f"latents have dimension {latents.z.shape[1]}, model {self.model_id!r} "
                                    f"decodes dimension {self.latent_dim}")
        parts = []
        for sl in self._chunks(len(latents), progress):
            lat = latents[sl]
            out = self._network(self.model.decode, lat.z.float())
            if isinstance(self.model, SFVAE):
                # The opacity channel is a probability: clamp what the decoder extrapolates.
                cloud = torch.cat([out[..., :6], out[..., 6:].clamp(0.0, 1.0)], -1).double()
                field = Field.from_cloud(cloud, lat.centers.double(), lat.log_size.double(), latents.sh_degree)
                parts.append(invert(field, sh_degree=latents.sh_degree, dtype=torch.float32))
            else:
                parts.append(self.model.to_splats(out, lat.centers.float(), lat.log_size.float()))
        if not parts:
            return Splats.empty(latents.sh_degree)
        return Splats.concat(parts)

    def reconstruct(self, splats: Splats, progress: ProgressCallback | None = None) -> Splats:
        """``decode(encode(splats))``, one chunk at a time (progress counts both passes of each chunk)."""
        parts = []
        for sl in self._chunks(len(splats), progress):
            parts.append(self.decode(self.encode(splats[sl])))
        return Splats.concat(parts) if parts else Splats.empty(self.sh_degree)


def load(name_or_path: str | Path, device: str | torch.device = "cpu",
         chunk_size: int = DEFAULT_CHUNK, precision: str = "auto") -> VAECodec:
    """A :class:`VAECodec` for a shipped model name, a model file, or a training output folder."""
    path, stem = resolve_model_file(name_or_path)
    digest = hashlib.sha256(path.read_bytes()).hexdigest()[:12]
    model, _ = load_model(path, device)
    return VAECodec(model, f"{stem}@{digest}", chunk_size, device, precision)
