"""Training loop for the SF-VAE and the parametric baseline, resumable and deterministic under a seed.

``train(config, out_dir)`` writes into ``out_dir``::

    config.json                      the TrainConfig (a resumed run must match it)
    provenance.json                  command, seeds, hash of the starting weights, code and versions
                                     (written at the start; the final model file carries it completed)
    log.csv                          one row per logged training step
    val.csv                          one row per validation
    checkpoints/step-NNNNNNN/        model.safetensors (weights + config metadata) and
                                     train_state.safetensors (optimizer state, RNG states, step)
    latest.json                      which checkpoint is committed (replaced atomically, last)
    model.safetensors                the final model (loadable with ``splatfield.vae.load``)

Every random draw comes from a seeded data generator or the seeded global torch RNG, and both states are
checkpointed, so an interrupted run resumed from its last checkpoint ends with the same weights and logs
as an uninterrupted one (same machine, same thread count), however it was interrupted: a checkpoint only
ever holds the state between two whole steps (Ctrl-C waits for the step to end), is written into a
hidden folder renamed into place when complete, and counts once ``latest.json`` names it, so a process
killed at any moment leaves the previous checkpoint in charge.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import save as st_save
from torch import Tensor

from .._atomic import atomic_write
from .._runlog import CsvLog, InterruptAtStepEnd
from ..errors import ConfigMismatchError, ModelFileError
from ..sh import sh_to_rgb
from ..splats import Splats
from . import distributed
from .data import GaussianDistribution, SplatStream, validation_splats
from .losses import MATCHINGS, ReconLoss, kl_divergence, make_loss, sinkhorn_w2, theta_mse, view_colour_mse
from .models import SFVAE, ParamVAE, model_from_config, reparameterise
from .provenance import finish_record, start_record
from .sh_fidelity import sh_band_r2

MODEL_FILE = "model.safetensors"
STATE_FILE = "train_state.safetensors"
LATEST_FILE = "latest.json"
PROVENANCE_FILE = "provenance.json"
META_KEY = "splatfield_vae"
# Fields that may change between an interrupted run and its resumption without changing the trajectory.
_RUNTIME_FIELDS = {"val_every", "ckpt_every", "log_every", "keep_checkpoints", "device"}


@dataclass
class TrainConfig:
    """Everything that defines a training run; flat fields so each maps to one CLI option.

    Model: ``model`` ("sfvae" or "param"), ``sh_degree``, ``latent_dim``, ``n_points`` (SF-VAE cloud
    size), ``encoder_widths``, ``decoder_width``, ``decoder_depth``, ``pooling``, ``geometry``, ``colour_input``,
    ``colour_head`` (SF-VAE; see :class:`~splatfield.vae.models.SFVAE`),
    ``param_width`` (None: match the SF-VAE's parameter count), ``param_depth`` (ParamVAE), ``activation``.

    Loss: ``loss`` is the field loss ("w2", "chamfer", or "none": ParamVAE on theta only), with colour
    weight ``lam`` (``opacity_weight``: None = ``lam``); for "chamfer", ``matching`` ("joint",
    "position" or "direction", see :func:`splatfield.vae.losses.chamfer`); for "w2", ``blur``, ``debias``, ``scaling``,
    ``sinkhorn_iters`` (per epsilon stage), ``sinkhorn_final_iters``. ``theta_weight`` weighs the
    ParamVAE's parameter-space MSE (ignored by the SF-VAE). ``view_weight`` weighs
    :func:`~splatfield.vae.losses.view_colour_mse`, the squared error of the view-dependent colour (SH bands
    >= 1) over the sphere, of the decoded colour function (SF-VAE: :meth:`SFVAE.decode_with_sh`, affine
    geometry only; ParamVAE: its decoded SH) against the Gaussian's: the field loss already counts it, but
    beside the DC colour and the geometry it is a small part of that loss. ``beta`` weighs the KL term.

    Optimisation: AdamW (``lr``, ``weight_decay``), linear warm-up over ``warmup_steps`` then cosine
    decay to ``lr * min_lr_ratio`` at ``steps``; ``samples`` (if set) overrides ``steps`` as
    ceil(samples / batch_size); ``grad_clip`` (0: off). ``init``: start from the weights of a trained model
    (shipped name, model file or run folder) of the same architecture instead of a random initialisation
    (a second stage; the optimiser and schedule start afresh).

    Data: synthetic Gaussians (``log_scale_min/max``, ``opacity_logit_min/max``, ``dc_std``,
    ``higher_sh_std``, ``band_sh_std``, ``sh_channel_corr``, ``sh_spread_range``: see
    :class:`~splatfield.vae.data.GaussianDistribution`), optionally mixed with ``pool_fraction`` of
    Gaussians drawn from the scenes in ``pool_paths`` (never the evaluation scenes). Validation:
    ``val_size`` Gaussians from ``val_seed``, every ``val_every`` steps, field W2 measured with ``val_blur`` /
    ``val_lam``.
    """

    model: str = "sfvae"
    sh_degree: int = 0
    latent_dim: int = 32
    n_points: int = 144
    encoder_widths: list[int] = field(default_factory=lambda: [64, 128, 256])
    decoder_width: int = 256
    decoder_depth: int = 2
    pooling: str = "max"
    geometry: str = "mlp"
    colour_input: str = "rgb"
    colour_head: str = "points"
    param_width: int | None = None
    param_depth: int = 2
    activation: str = "relu"

    loss: str = "w2"
    lam: float = 1.0
    opacity_weight: float | None = None
    matching: str = "joint"
    blur: float = 0.02
    debias: bool = True
    scaling: float = 0.5
    sinkhorn_iters: int = 2
    sinkhorn_final_iters: int = 10
    theta_weight: float = 1.0
    view_weight: float = 0.0
    beta: float = 1e-3

    lr: float = 1e-3
    weight_decay: float = 0.01
    warmup_steps: int = 100
    min_lr_ratio: float = 0.0
    batch_size: int = 1000
    steps: int = 2000
    samples: int | None = None
    grad_clip: float = 0.0
    seed: int = 0
    init: str | None = None

    log_scale_min: float = -8.0
    log_scale_max: float = 0.0
    opacity_logit_min: float = -5.0
    opacity_logit_max: float = 10.0
    dc_std: float = 1.0
    higher_sh_std: float = 0.05
    band_sh_std: list[float] | None = None
    sh_channel_corr: float = 0.0
    sh_spread_range: list[float] = field(default_factory=lambda: [1.0, 1.0])
    pool_paths: list[str] = field(default_factory=list)
    pool_fraction: float = 0.0

    val_size: int = 1000
    val_seed: int = 1234
    val_every: int = 200
    val_blur: float = 0.01
    val_lam: float = 0.01
    ckpt_every: int = 200
    keep_checkpoints: int = 2
    log_every: int = 10
    device: str = "auto"

    def __post_init__(self) -> None:
        if self.model not in ("sfvae", "param"):
            raise ValueError(f"model must be 'sfvae' or 'param', got {self.model!r}")
        if self.loss not in ("w2", "chamfer", "none"):
            raise ValueError(f"loss must be 'w2', 'chamfer' or 'none', got {self.loss!r}")
        if self.matching not in MATCHINGS:
            raise ValueError(f"matching must be one of {', '.join(MATCHINGS)}, got {self.matching!r}")
        if self.model == "sfvae" and self.loss == "none":
            raise ValueError("the SF-VAE needs a field loss ('w2' or 'chamfer')")
        if self.model == "param" and self.loss == "none" and self.theta_weight <= 0:
            raise ValueError("ParamVAE with loss='none' needs theta_weight > 0")
        if self.view_weight < 0:
            raise ValueError(f"view_weight must be >= 0, got {self.view_weight}")
        if self.model == "sfvae" and self.view_weight > 0 and self.geometry != "affine":
            raise ValueError("view_weight > 0 needs geometry='affine' for the SF-VAE")
        self.encoder_widths = [int(w) for w in self.encoder_widths]
        if self.band_sh_std is not None:
            self.band_sh_std = [float(x) for x in self.band_sh_std]
        self.sh_spread_range = [float(x) for x in self.sh_spread_range]
        self.distribution()  # validates the data fields
        self.pool_paths = [str(p) for p in self.pool_paths]

    @property
    def total_steps(self) -> int:
        return math.ceil(self.samples / self.batch_size) if self.samples else self.steps

    def distribution(self) -> GaussianDistribution:
        return GaussianDistribution((self.log_scale_min, self.log_scale_max),
                                    (self.opacity_logit_min, self.opacity_logit_max),
                                    self.dc_std, self.higher_sh_std,
                                    None if self.band_sh_std is None else tuple(self.band_sh_std),  # type: ignore[arg-type]
                                    self.sh_channel_corr, tuple(self.sh_spread_range))  # type: ignore[arg-type]

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> TrainConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown TrainConfig fields: {', '.join(unknown)}")
        return cls(**d)

    @classmethod
    def from_json(cls, path: str | Path) -> TrainConfig:
        return cls.from_dict(json.loads(Path(path).read_text()))

    def save(self, path: str | Path) -> None:
        with atomic_write(path, "w") as f:
            json.dump(self.to_dict(), f, indent=2)

    def build_model(self) -> SFVAE | ParamVAE:
        """A freshly initialised model for this config (initialisation uses the global torch RNG)."""
        if self.model == "sfvae":
            return SFVAE(self.latent_dim, self.n_points, self.encoder_widths, self.decoder_width,
                         self.decoder_depth, self.sh_degree, self.activation, pooling=self.pooling,
                         geometry=self.geometry, colour_input=self.colour_input, colour_head=self.colour_head)
        return ParamVAE(self.sh_degree, self.latent_dim, self.param_width, self.param_depth, self.activation)

    def field_loss(self) -> ReconLoss | None:
        if self.loss == "none":
            return None
        if self.loss == "chamfer":
            return make_loss("chamfer", lam=self.lam, opacity_weight=self.opacity_weight, matching=self.matching)
        return make_loss("w2", lam=self.lam, opacity_weight=self.opacity_weight, blur=self.blur,
                         debias=self.debias, scaling=self.scaling, iters_per_stage=self.sinkhorn_iters,
                         final_iters=self.sinkhorn_final_iters)


def lr_at(config: TrainConfig, step: int) -> float:
    """Learning rate for optimisation step ``step`` (0-based): linear warm-up, then cosine decay."""
    total = config.total_steps
    if step < config.warmup_steps:
        return config.lr * (step + 1) / config.warmup_steps
    progress = (step - config.warmup_steps) / max(1, total - config.warmup_steps)
    cos = 0.5 * (1 + math.cos(math.pi * min(1.0, progress)))
    return config.lr * (config.min_lr_ratio + (1 - config.min_lr_ratio) * cos)


def _device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


# ------------------------------------------------------------------------------------------ batches
def _field_cloud(splats: Splats, n_points: int) -> Tensor:
    """(N, P, 7) float32 cloud; sampled in float64 so thin splats keep their colours, then cast."""
    from ..field import sample

    return sample(splats, n_points=n_points).cloud().float()


def _sfvae_batch(model: SFVAE, splats: Splats, device: torch.device) -> tuple[Tensor, Tensor]:
    """(encoder input, target cloud (N, P, 7)) float32 on ``device``, from one float64 field."""
    from ..field import sample

    with torch.no_grad():
        field = sample(splats, n_points=model.n_points)
        return model.encoder_input(field).to(device), field.cloud().float().to(device)


def _zero_centred(splats: Splats) -> Splats:
    return splats.replace(means=torch.zeros_like(splats.means))


def batch_losses(model: SFVAE | ParamVAE, splats: Splats, config: TrainConfig,
                 field_loss: ReconLoss | None, device: torch.device) -> dict[str, Tensor]:
    """Loss terms of one batch (means over the batch); ``"loss"`` is the total to minimise.

    SF-VAE: field loss between the decoded and the sampled cloud. ParamVAE: ``theta_weight`` * MSE on
    its representation plus (unless ``loss == "none"``) the same field loss, with the decoded Gaussians
    sampled into a field differentiably. Both: plus ``view_weight`` * :func:`view_colour_mse` (term
    ``"view"``) when it is positive.
    """
    out: dict[str, Tensor] = {}
    with_view = config.view_weight > 0 and splats.sh_degree > 0
    if isinstance(model, SFVAE):
        inputs, cloud = _sfvae_batch(model, splats, device)
        mu, logvar = model.encode(inputs)
        z = reparameterise(mu, logvar, model.training)
        if with_view:
            recon, pred_sh = model.decode_with_sh(z)
            out["view"] = view_colour_mse(pred_sh, splats.sh.to(device)).mean()
        else:
            recon = model.decode(z)
        out["recon"] = field_loss(recon, cloud).mean()  # type: ignore[misc]
        total = out["recon"]
    else:
        rep, _ = model.represent(splats)
        rep = rep.to(device)
        pred, mu, logvar = model(rep)
        out["theta"] = theta_mse(pred, rep).mean()
        total = config.theta_weight * out["theta"]
        if with_view:
            n = len(rep)
            out["view"] = view_colour_mse(pred[:, 8:].reshape(n, -1, 3), rep[:, 8:].reshape(n, -1, 3)).mean()
        if field_loss is not None:
            n = len(rep)
            zeros = torch.zeros(n, device=device)
            decoded = model.to_splats(pred, torch.zeros(n, 3, device=device), zeros)
            with torch.no_grad():
                target = _field_cloud(_zero_centred(splats), config.n_points).to(device)
            out["recon"] = field_loss(_field_cloud(decoded, config.n_points), target).mean()
            total = total + out["recon"]
    if with_view:
        total = total + config.view_weight * out["view"]
    out["kl"] = kl_divergence(mu, logvar).mean()
    out["loss"] = total + config.beta * out["kl"]
    return out


# ------------------------------------------------------------------------------------------ evaluation
def gaussian_errors(pred: Splats, target: Splats) -> dict[str, float]:
    """Parameter errors of reconstructed Gaussians, invariant to the equivalent parameterisations.

    Returns: ``log_scale_mae`` (sorted log-scales), ``cov_rel_err`` (mean relative Frobenius error of the
    covariance), ``opacity_mae``, ``rgb_mae`` (DC colour), ``sh_r2_dc`` and, with bands >= 1,
    ``sh_rest_rmse``, ``view_mse`` (:func:`view_colour_mse`, mean) and ``sh_r2_rest``, ``sh_r2_b1``... (R^2 of
    the coefficients per band, :func:`~splatfield.vae.sh_fidelity.sh_band_r2`).
    """
    ls_p = pred.log_scales.sort(-1, descending=True).values
    ls_t = target.log_scales.sort(-1, descending=True).values
    cp, ct = pred.covariances.double(), target.covariances.double()
    cov_err = (cp - ct).flatten(1).norm(dim=1) / ct.flatten(1).norm(dim=1).clamp_min(1e-300)
    errors = {
        "log_scale_mae": float((ls_p - ls_t).abs().mean()),
        "cov_rel_err": float(cov_err.mean()),
        "opacity_mae": float((pred.opacities - target.opacities).abs().mean()),
        "rgb_mae": float((sh_to_rgb(pred.sh[:, 0]) - sh_to_rgb(target.sh[:, 0])).abs().mean()),
    }
    deg = min(pred.sh_degree, target.sh_degree)
    k = (deg + 1) ** 2
    if deg > 0:
        errors["sh_rest_rmse"] = float((pred.sh[:, 1:k] - target.sh[:, 1:k]).pow(2).mean().sqrt())
        errors["view_mse"] = float(view_colour_mse(pred.sh[:, :k], target.sh[:, :k]).mean())
    errors.update({f"sh_r2_{band}": r2 for band, r2 in sh_band_r2(pred.sh[:, :k], target.sh[:, :k]).items()})
    return errors


@torch.no_grad()
def evaluate(model: SFVAE | ParamVAE, splats: Splats, config: TrainConfig, device: torch.device,
             chunk: int = 1000) -> dict[str, float]:
    """Validation metrics of ``model`` (eval mode, z = mu) on ``splats``.

    Returns the training loss terms (``recon``, ``theta``, ``kl``, ``loss``), ``w2`` (Sinkhorn W2
    between decoded and sampled clouds with ``val_blur`` / ``val_lam``, like the paper code's evaluation
    metric) and :func:`gaussian_errors` of the decoded Gaussians (SF-VAE: inverted from the decoded field).
    """
    from ..field import Field, invert, sample

    was_training = model.training
    model.eval()
    field_loss = config.field_loss()
    sums: dict[str, float] = {}
    preds = []
    for start in range(0, len(splats), chunk):
        part = splats[start:start + chunk]
        target_field = sample(part, n_points=config.n_points)  # float64
        target = target_field.cloud().float().to(device)
        terms: dict[str, Tensor] = {}
        if isinstance(model, SFVAE):
            recon, mu, logvar = model(model.encoder_input(target_field).to(device))
            decoded = invert(Field.from_cloud(recon.cpu().double(), target_field.centers,
                                              target_field.log_size, part.sh_degree))
            terms["recon"] = field_loss(recon, target)  # type: ignore[misc]
            total = terms["recon"]
        else:
            rep, log_size = model.represent(part)
            pred, mu, logvar = model(rep.to(device))
            decoded = model.to_splats(pred.cpu(), part.means, log_size)
            recon = sample(decoded, n_points=config.n_points).cloud().float().to(device)
            terms["theta"] = theta_mse(pred, rep.to(device))
            total = config.theta_weight * terms["theta"]
            if field_loss is not None:
                terms["recon"] = field_loss(recon, target)
                total = total + terms["recon"]
        if config.view_weight > 0 and part.sh_degree > 0:
            # of the decoded Gaussians' SH (for the SF-VAE's affine decoder the same as decode_with_sh's);
            # reported alone as view_mse by gaussian_errors
            total = total + config.view_weight * view_colour_mse(decoded.sh.to(device), part.sh.to(device))
        terms["kl"] = kl_divergence(mu, logvar)
        terms["loss"] = total + config.beta * terms["kl"]
        terms["w2"] = sinkhorn_w2(recon, target, lam=config.val_lam, blur=config.val_blur, scaling=0.7,
                                  iters_per_stage=3, final_iters=50, debias=False)
        for k, v in terms.items():
            sums[k] = sums.get(k, 0.0) + float(v.sum())
        preds.append(decoded)
    model.train(was_training)
    metrics = {k: v / len(splats) for k, v in sums.items()}
    metrics.update(gaussian_errors(Splats.concat(preds), splats))
    return metrics


# ------------------------------------------------------------------------------------------ checkpoints
def save_model(model: SFVAE | ParamVAE, path: str | Path, step: int, extra: dict | None = None) -> None:
    """Write weights and config as one self-contained safetensors file (atomic)."""
    meta = {"config": model.config, "step": step, **(extra or {})}
    tensors = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    data = st_save(tensors, metadata={META_KEY: json.dumps(meta)})
    with atomic_write(path) as f:
        f.write(data)


def _read_safetensors(path: Path) -> tuple[dict[str, Tensor], dict[str, str]]:
    """Every tensor and the metadata of a safetensors file, read in one pass."""
    from safetensors import SafetensorError, safe_open

    try:
        with safe_open(str(path), framework="pt") as f:
            return {k: f.get_tensor(k) for k in f.keys()}, f.metadata() or {}
    except SafetensorError as e:
        raise ModelFileError(f"{path} is not a readable safetensors file (truncated or corrupt?): {e}") from None


def _load_weights(model: SFVAE | ParamVAE, tensors: dict[str, Tensor], path: Path) -> None:
    """Load ``tensors`` into ``model``, or raise one ModelFileError naming every tensor that does not fit."""
    expected = model.state_dict().keys()
    missing, unexpected = sorted(expected - tensors.keys()), sorted(tensors.keys() - expected)
    problems = [f"{what} {_few(names)}" for what, names in (("missing", missing), ("unexpected", unexpected))
                if names]
    if not problems:
        try:
            model.load_state_dict(tensors)
        except RuntimeError as e:
            # Which shapes fit is only known after the model's load hooks (old Conv1d-shaped weights load
            # into Linear layers), so torch decides; it lists one "size mismatch for NAME: ..." per line.
            lines = [line.strip().rstrip(".") for line in str(e).splitlines()[1:] if line.strip()]
            problems = [_few(lines, limit=2, sep="; ")]
    if problems:
        raise ModelFileError(f"{path}: weights do not fit the {model.kind} architecture in its metadata: "
                             + "; ".join(problems))


def _few(items: list[str], limit: int = 4, sep: str = ", ") -> str:
    """The first ``limit`` items and how many more: a message stays one readable line."""
    return sep.join(items[:limit]) + (f" and {len(items) - limit} more" if len(items) > limit else "")


def load_model(path: str | Path, device: str | torch.device = "cpu") -> tuple[SFVAE | ParamVAE, dict]:
    """Read a model file written by :func:`save_model` -> (model in eval mode, metadata).

    Raises:
        FileNotFoundError: no file at ``path``.
        ModelFileError: the file is not safetensors (or is truncated / corrupt), is a safetensors file
            without splatfield metadata, its metadata does not build a model, or its weights do not fit
            that model (missing, unexpected or misshapen tensors). The one-line message names the file.
    """
    path = Path(path)
    tensors, metadata = _read_safetensors(path)
    raw = metadata.get(META_KEY)
    if raw is None:
        raise ModelFileError(f"{path} is not a splatfield VAE model file: it has no '{META_KEY}' metadata")
    try:
        meta = json.loads(raw)
        model = model_from_config(meta["config"])
    except (ValueError, TypeError, KeyError, AttributeError, RuntimeError) as e:
        # Building runs the constructors on untrusted values: any of these means "not a model we can build".
        raise ModelFileError(f"{path}: its '{META_KEY}' metadata does not describe a model "
                             f"({type(e).__name__}: {e})") from None
    _load_weights(model, tensors, path)
    return model.to(device).eval(), meta


def _load_init(model: SFVAE | ParamVAE, init: str) -> Path:
    """Copy the weights of the trained model ``init`` into ``model`` (the architectures must match) -> its file."""
    from .model_file import resolve_model_file

    path, _ = resolve_model_file(init)
    source, _ = load_model(path)
    mine, theirs = model.config, source.config
    diff = sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))
    if diff:
        values = "; ".join(f"{k}: {mine.get(k)!r} in the config, {theirs.get(k)!r} in the model" for k in diff)
        raise ConfigMismatchError(f"init model {init!r} has another architecture: differs in {', '.join(diff)} "
                                  f"({values})")
    model.load_state_dict(source.state_dict())
    return path


def _optimizer_tensors(opt: torch.optim.Optimizer) -> tuple[dict[str, Tensor], dict]:
    sd = opt.state_dict()
    tensors, scalars = {}, {}
    for idx, st in sd["state"].items():
        for k, v in st.items():
            if isinstance(v, Tensor):
                tensors[f"opt.{idx}.{k}"] = v.detach().cpu().contiguous()
            else:
                scalars[f"{idx}.{k}"] = v
    return tensors, {"param_groups": sd["param_groups"], "scalars": scalars}


def _restore_optimizer(opt: torch.optim.Optimizer, tensors: dict[str, Tensor], meta: dict,
                       device: torch.device) -> None:
    state: dict[int, dict[str, Any]] = {}
    for key, v in tensors.items():
        if key.startswith("opt."):
            _, idx, name = key.split(".", 2)
            # Adam's step counter stays on the CPU; moments live with the parameters.
            state.setdefault(int(idx), {})[name] = v if name == "step" else v.to(device)
    for key, v in meta["scalars"].items():
        idx, name = key.split(".", 1)
        state.setdefault(int(idx), {})[name] = v
    opt.load_state_dict({"state": state, "param_groups": meta["param_groups"]})


def _save_checkpoint(out_dir: Path, model: SFVAE | ParamVAE, opt: torch.optim.Optimizer,
                     stream_states: list[Tensor], step: int, elapsed_s: float, keep: int, logs: list[CsvLog]) -> None:
    """Commit the state after ``step`` whole steps: written aside, renamed into place, then named in latest.json.

    Only a complete ``checkpoints/step-N`` folder is ever renamed into place, and ``latest.json`` (the
    commit) is replaced after it, so a process killed at any moment leaves ``latest.json`` naming a whole
    checkpoint; the leftovers of the write it died in are ignored on resume and removed by the next commit.
    """
    root = out_dir / "checkpoints"
    final = root / f"step-{step:07d}"
    partial = root / f".{final.name}.partial"
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir(parents=True)
    save_model(model, partial / MODEL_FILE, step)
    tensors, opt_meta = _optimizer_tensors(opt)
    tensors["rng.data"] = stream_states[0]
    for rank, state in enumerate(stream_states[1:], start=1):  # the other ranks' data streams
        tensors[f"rng.data.rank{rank}"] = state
    tensors["rng.torch"] = torch.get_rng_state()
    if torch.cuda.is_available():
        tensors["rng.cuda"] = torch.cuda.get_rng_state()
    meta = {"step": step, "elapsed_s": elapsed_s, "optimizer": opt_meta, "world_size": len(stream_states)}
    data = st_save(tensors, metadata={META_KEY: json.dumps(meta)})
    with atomic_write(partial / STATE_FILE) as f:
        f.write(data)
    # The logs' rows up to this step must be on disk before the commit vouches for them.
    for log in logs:
        log.sync()
    # A folder of this step can only be an uncommitted one: checkpoints are written for steps past the
    # committed one, so this is the leftover of a process killed before its commit.
    if final.exists():
        shutil.rmtree(final)
    os.replace(partial, final)
    with atomic_write(out_dir / LATEST_FILE, "w") as f:
        json.dump({"step": step, "dir": str(final.relative_to(out_dir))}, f)
    done = sorted(d for d in root.glob("step-*") if d.name <= final.name)
    leftovers = [*root.glob(".step-*.partial"), *(d for d in root.glob("step-*") if d.name > final.name)]
    for d in leftovers + (done[:-keep] if keep > 0 else []):
        shutil.rmtree(d, ignore_errors=True)


def _load_checkpoint(out_dir: Path, model: SFVAE | ParamVAE, opt: torch.optim.Optimizer, stream: SplatStream,
                     device: torch.device, data_seed: int) -> tuple[int, float]:
    """Restore the committed checkpoint -> (its step, training seconds spent until then).

    Each rank continues its own data stream when the checkpoint was written by as many ranks; with another
    number of ranks every stream starts afresh from a seed of (data seed, rank, step), so a resumed run is
    reproducible but is not the run it would have been without the change.
    """
    latest = json.loads((out_dir / LATEST_FILE).read_text())
    ckpt = out_dir / latest["dir"]
    weights, _ = _read_safetensors(ckpt / MODEL_FILE)
    _load_weights(model, weights, ckpt / MODEL_FILE)
    tensors, metadata = _read_safetensors(ckpt / STATE_FILE)
    meta = json.loads(metadata[META_KEY])
    _restore_optimizer(opt, tensors, meta["optimizer"], device)
    rank, size = distributed.world()
    if int(meta.get("world_size", 1)) == size:
        stream.set_state(tensors["rng.data" if rank == 0 else f"rng.data.rank{rank}"])
    else:
        stream.generator.manual_seed(distributed.rank_seed(data_seed, rank) + 7919 * int(meta["step"]))
    torch.set_rng_state(tensors["rng.torch"])
    if rank > 0:  # the reparameterisation noise of the other ranks must differ from rank 0's
        torch.manual_seed(int(torch.randint(0, 2**62, (1,))) + rank)
    if "rng.cuda" in tensors and torch.cuda.is_available():
        torch.cuda.set_rng_state(tensors["rng.cuda"])
    # Checkpoints from before the clock was saved restart it at zero.
    return int(meta["step"]), float(meta.get("elapsed_s", 0.0))


# ------------------------------------------------------------------------------------------ logs
def _load_pool(paths: list[str]) -> Splats | None:
    if not paths:
        return None
    from ..io import load

    # without their extras: files from different tools carry different columns, which training does not use
    return Splats.concat([load(p).without_extras().to("cpu", torch.float32) for p in paths])


# ------------------------------------------------------------------------------------------ train
def train(config: TrainConfig, out_dir: str | Path, resume: bool = True, progress: bool = True,
          stop_after: int | None = None, nproc: int = 1) -> Path:
    """Train a VAE as ``config`` says, writing logs and checkpoints into ``out_dir``.

    With ``nproc`` > 1 the run goes on ``nproc`` processes of this machine (data-parallel, see
    :mod:`splatfield.vae.distributed`); inside a process group (torchrun, or those processes) every rank
    calls this and rank 0 writes the files.

    Args:
        config: the run.
        out_dir: created if missing. With ``resume`` and a checkpoint there, training continues from it
            (same schedule, same data stream); the saved config must match except for runtime fields.
            Without ``resume`` an existing run there is overwritten.
        progress: show a rich progress bar.
        stop_after: stop after this step with a checkpoint, as if interrupted (time-sliced runs).
        nproc: processes to train on (``config.batch_size`` is split among them and must divide by it). A
            checkpoint resumes with any number of processes.

    Returns:
        Path of the final model file (``out_dir/model.safetensors``), or of the newest checkpoint's model
        file when stopped early. Ctrl-C lets the current step finish, writes a checkpoint and raises
        KeyboardInterrupt; a second Ctrl-C raises at once (the last checkpoint stays in charge).

    Raises:
        ConfigMismatchError: resuming with a config that differs from the saved one in more than the
            runtime fields, or ``config.init`` names a model of another architecture.
        ModelFileError: ``config.init`` or a checkpoint is not a readable model file.
    """
    if nproc < 1:
        raise ValueError(f"nproc must be >= 1, got {nproc}")
    distributed.init_from_env(config.device)
    rank, size = distributed.world()
    if nproc > 1 and size == 1:
        if config.batch_size % nproc:
            raise ValueError(f"batch_size {config.batch_size} does not divide among {nproc} processes")
        backend = distributed.backend_for(_device(config.device))
        distributed.launch(train, nproc, backend, config, out_dir, resume=resume, progress=progress,
                           stop_after=stop_after)
        return _result_path(Path(out_dir), config.total_steps)
    if config.batch_size % size:
        raise ValueError(f"batch_size {config.batch_size} does not divide among {size} processes")
    out_dir = Path(out_dir)
    device = _device(config.device)
    if device.type == "cuda" and size > 1:
        device = torch.device("cuda", torch.cuda.current_device())
    total = config.total_steps
    resuming = resume and (out_dir / LATEST_FILE).exists()
    if rank > 0:  # rank 0 prepares the folder (below) before the others read it
        distributed.barrier()
    else:
        out_dir.mkdir(parents=True, exist_ok=True)
    if rank == 0 and resuming:
        saved = TrainConfig.from_json(out_dir / "config.json").to_dict()
        mine = config.to_dict()
        diff = sorted(k for k in mine if k not in _RUNTIME_FIELDS and mine[k] != saved.get(k))
        if diff:
            raise ConfigMismatchError(f"cannot resume {out_dir}: config differs in {', '.join(diff)} "
                                      "(resume=False, or --no-resume, starts it over)")
    elif rank == 0:
        # A fresh run: nothing of an earlier one may pass for this one's checkpoint or final model.
        shutil.rmtree(out_dir / "checkpoints", ignore_errors=True)
        (out_dir / LATEST_FILE).unlink(missing_ok=True)
        (out_dir / MODEL_FILE).unlink(missing_ok=True)
    if rank == 0:
        config.save(out_dir / "config.json")

    torch.manual_seed(config.seed)
    model = config.build_model().to(device).train()
    opt = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    seeds = {"seed": config.seed, "data_seed": config.seed + 1, "val_seed": config.val_seed}
    stream = SplatStream(config.batch_size // size, config.sh_degree,
                         distributed.rank_seed(seeds["data_seed"], rank), config.distribution(),
                         _load_pool(config.pool_paths), config.pool_fraction)
    if rank > 0 and not resuming:
        torch.manual_seed(config.seed + 7919 * rank)  # each rank its own reparameterisation noise
    if resuming:
        step, elapsed_before = _load_checkpoint(out_dir, model, opt, stream, device, seeds["data_seed"])
        # runs begun before provenance was recorded lack the file: what is known now is recorded then
        started = json.loads((out_dir / PROVENANCE_FILE).read_text()) if (out_dir / PROVENANCE_FILE).exists() \
            else {**start_record(seeds, {}, None, None, config.pool_paths, device), "initial_weights_sha256": None}
    else:
        init_path = _load_init(model, config.init) if config.init is not None else None
        step, elapsed_before = 0, 0.0
        started = start_record(seeds, model.state_dict(), config.init, init_path, config.pool_paths, device)
        if rank == 0:
            with atomic_write(out_dir / PROVENANCE_FILE, "w") as f:
                json.dump({**started, "processes": size}, f, indent=1)
    if rank == 0:
        distributed.barrier()  # the folder is ready: the other ranks go on
    distributed.broadcast_parameters(model)
    val_set = validation_splats(config.val_size, config.sh_degree, config.val_seed, config.distribution())
    log = CsvLog(out_dir / "log.csv", step if resuming else None) if rank == 0 else None
    val_log = CsvLog(out_dir / "val.csv", step if resuming else None) if rank == 0 else None
    field_loss = config.field_loss()
    end = total if stop_after is None else min(total, stop_after)

    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    bar = Progress(TextColumn("[bold]vae train"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                   TextColumn("{task.fields[info]}"), TimeElapsedColumn(), TimeRemainingColumn(),
                   disable=not progress or rank > 0)
    t0 = time.perf_counter() - elapsed_before  # elapsed_s counts training time across resumptions
    with InterruptAtStepEnd() as interrupt, bar:
        task = bar.add_task("train", total=total, completed=step, info="")
        while step < end:
            lr = lr_at(config, step)
            for group in opt.param_groups:
                group["lr"] = lr
            terms = batch_losses(model, next(stream).to(device), config, field_loss, device)
            opt.zero_grad(set_to_none=True)
            terms["loss"].backward()
            distributed.average_gradients(model)
            if config.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip)
            opt.step()
            step += 1
            # Read once: a Ctrl-C arriving after this line is handled at the end of the next step (or on
            # leaving the loop), never between this step's checkpoint and the raise. Every rank learns of
            # a Ctrl-C that any rank saw, so they all checkpoint and stop at the same step.
            mean_terms, (interrupted,) = distributed.mean_over_ranks(
                [float(v.detach()) for v in terms.values()], [interrupt.pending])
            values = dict(zip(terms, mean_terms, strict=True))
            if rank == 0 and (step % config.log_every == 0 or step == end):
                elapsed = time.perf_counter() - t0
                log.write({"step": step, "lr": lr, **values, "elapsed_s": round(elapsed, 3)})
            bar.update(task, completed=step, info=f"loss {values['loss']:.4g}")
            if rank == 0 and (step % config.val_every == 0 or step == total):
                metrics = evaluate(model, val_set, config, device, chunk=config.batch_size)
                val_log.write({"step": step, **metrics})
            if step % config.ckpt_every == 0 or step == end or interrupted:
                states = distributed.gather_tensors(stream.state())
                if rank == 0:
                    _save_checkpoint(out_dir, model, opt, states, step, time.perf_counter() - t0,
                                     config.keep_checkpoints, [log, val_log])
                distributed.barrier()  # the checkpoint is committed before any rank goes on or stops
            if interrupted:
                raise KeyboardInterrupt
    if step == total and rank == 0:
        provenance = finish_record(started, step, time.perf_counter() - t0)
        save_model(model, out_dir / MODEL_FILE, step, {"train_config": config.to_dict(), "provenance": provenance})
    distributed.barrier()
    return _result_path(out_dir, total)


def _result_path(out_dir: Path, total: int) -> Path:
    """The final model of a finished run, else the newest checkpoint's model."""
    if (out_dir / MODEL_FILE).exists():
        return out_dir / MODEL_FILE
    latest = json.loads((out_dir / LATEST_FILE).read_text())
    return out_dir / latest["dir"] / MODEL_FILE


def main(argv: list[str] | None = None) -> None:
    """``python -m splatfield.vae.train CONFIG.json OUT_DIR [--no-resume] [--nproc N]``; also
    ``torchrun --nproc-per-node N -m splatfield.vae.train CONFIG.json OUT_DIR``."""
    import argparse

    p = argparse.ArgumentParser(prog="python -m splatfield.vae.train", description=main.__doc__)
    p.add_argument("config", help="TrainConfig as JSON (fields not given keep their defaults)")
    p.add_argument("out_dir")
    p.add_argument("--no-resume", action="store_true")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--stop-after", type=int, default=None)
    p.add_argument("--nproc", type=int, default=1, help="processes to start (under torchrun: leave at 1)")
    a = p.parse_args(argv)
    path = train(TrainConfig.from_json(a.config), a.out_dir, resume=not a.no_resume,
                 progress=not a.no_progress, stop_after=a.stop_after, nproc=a.nproc)
    if distributed.world()[0] == 0:
        print(path)


if __name__ == "__main__":
    main()
