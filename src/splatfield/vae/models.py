"""The two VAEs: the submanifold-field VAE (SF-VAE) and the parametric baseline (ParamVAE).

Both share one interface: ``encode(x) -> (mu, logvar)``, ``decode(z) -> output``,
``forward(x) -> (output, mu, logvar)`` (the latent is sampled in training mode and is ``mu`` in eval
mode), a JSON-serialisable ``config`` and ``from_config``. The latent is (B, D).

* :class:`SFVAE` reads a coloured cloud (B, P, 7) sampled on a Gaussian's iso-probability ellipsoid
  (size and position normalised out) and decodes a cloud (B, P, 7) by deforming a unit-sphere template.
* :class:`ParamVAE` reads the Gaussian's parameters minus position (B, F) and decodes them directly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor, nn

from ..field import Field, directions, sphere_template
from ..geometry import canonical_rotation, orthogonal_polar_factor
from ..sh import num_sh_coeffs, sh_basis
from ..splats import Splats

_ACTIVATIONS = {"relu": nn.ReLU, "silu": nn.SiLU, "gelu": nn.GELU}
# Clamp of the log-variance head: keeps exp(logvar) sane early on. The floor caps how precisely a latent can
# be known (posterior std >= e^-5 = 0.0067): at -6 (std 0.05) both models pressed against it, the SF-VAE with
# 27% of its log-variances on the floor and its KL at the floor's ceiling (docs/VAE.md).
LOGVAR_RANGE = (-10.0, 3.0)
GEOMETRIES = ("mlp", "affine")
COLOUR_INPUTS = ("rgb", "sh", "sh+mean")
COLOUR_HEADS = ("points", "sh")


def _activation(name: str) -> nn.Module:
    if name not in _ACTIVATIONS:
        raise ValueError(f"unknown activation {name!r}; choose from {sorted(_ACTIVATIONS)}")
    return _ACTIVATIONS[name]()


def reparameterise(mu: Tensor, logvar: Tensor, training: bool) -> Tensor:
    """A latent sample ``mu + eps exp(logvar / 2)`` (global torch RNG) in training, ``mu`` otherwise."""
    if not training:
        return mu
    return mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)


class _TemplateMLP(nn.Module):
    """Per-point MLP ``(point (3), z (D)) -> out``; ``depth`` hidden layers of ``width``.

    The first layer is split into a point part and a latent part: ``W [p; z] = W_p p + W_z z``, so
    ``W_z z`` is computed once per sample instead of once per point (same function, less work).
    """

    def __init__(self, latent_dim: int, width: int, depth: int, out_dim: int, activation: str) -> None:
        super().__init__()
        self.point_in = nn.Linear(3, width, bias=False)
        self.latent_in = nn.Linear(latent_dim, width)
        layers: list[nn.Module] = [_activation(activation)]
        for _ in range(depth - 1):
            layers += [nn.Linear(width, width), _activation(activation)]
        layers.append(nn.Linear(width, out_dim))
        self.body = nn.Sequential(*layers)

    def forward(self, points: Tensor, z: Tensor) -> Tensor:
        """points: (P, 3) or (B, P, 3); z: (B, D) -> (B, P, out_dim)."""
        return self.body(self.point_in(points) + self.latent_in(z).unsqueeze(1))


class _AffineHead(nn.Module):
    """Latent -> 3x3 linear map ``A`` (``depth`` hidden layers of ``width``); the decoded cloud is ``A t_i``.

    Its last layer starts at ``A = I`` (zero weights, identity bias): the template itself.
    """

    def __init__(self, latent_dim: int, width: int, depth: int, activation: str) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        for i in range(depth):
            layers += [nn.Linear(latent_dim if i == 0 else width, width), _activation(activation)]
        out = nn.Linear(width, 9)
        nn.init.zeros_(out.weight)
        with torch.no_grad():
            out.bias.copy_(torch.eye(3).reshape(9))
        self.body = nn.Sequential(*layers, out)

    def forward(self, z: Tensor) -> Tensor:
        """z (B, D) -> A (B, 3, 3)."""
        return self.body(z).reshape(-1, 3, 3)


class _LatentMLP(nn.Module):
    """Latent -> ``out_dim`` numbers per Gaussian (``depth`` hidden layers of ``width``)."""

    def __init__(self, latent_dim: int, width: int, depth: int, out_dim: int, activation: str) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        for i in range(depth):
            layers += [nn.Linear(latent_dim if i == 0 else width, width), _activation(activation)]
        self.body = nn.Sequential(*layers, nn.Linear(width, out_dim))

    def forward(self, z: Tensor) -> Tensor:
        return self.body(z)


def view_colour_features(field: Field, sh_degree: int) -> Tensor:
    """(N, P, 3 (K - 1)) per-point view-dependent colour times the SH basis of bands 1..``sh_degree``.

    Point i of a cloud gets ``(c_i - mean_j c_j) Y_k(d_i)`` for k = 1..K-1 (channels fastest), with d_i its
    colour direction read from the points (:func:`splatfield.field.directions`). On a sampled field the
    mean over the points is ``sh_k / (4 pi)`` exactly (the template is a 7-design), so the SH of bands 1-3
    are a linear read-out of the mean-pooled input; subtracting the mean colour (the DC part) first removes
    the per-point term that averages to zero but would dominate each point's value. In the field's dtype.
    """
    n_sh = num_sh_coeffs(sh_degree)
    if n_sh == 1:
        return field.colors.new_zeros(*field.colors.shape[:2], 0)
    basis = sh_basis(sh_degree, directions(field).to(field.colors))[..., 1:]    # (N, P, K - 1)
    view = field.colors - field.colors.mean(1, keepdim=True)                     # (N, P, 3)
    return (basis.unsqueeze(-1) * view.unsqueeze(-2)).flatten(2)


def _squeeze_conv_weights(state_dict: dict, prefix: str, *args: object) -> None:
    """Checkpoints from before the encoder used Linear layers store (out, in, 1) Conv1d weights."""
    for key, value in state_dict.items():
        if key.startswith(prefix + "point_net.") and key.endswith(".weight") and value.ndim == 3:
            state_dict[key] = value.squeeze(-1)


class SFVAE(nn.Module):
    """Submanifold-field VAE: PointNet encoder, sphere-template decoders g_c (geometry), g_f (colour).

    Args:
        latent_dim: D.
        n_points: P, the number of template / cloud points.
        encoder_widths: per-point layer widths after the 7 input channels (shared linear map, BatchNorm over
            all points of the batch, activation), followed by a max-pool and linear heads for mean and
            log-variance.
        decoder_width, decoder_depth: hidden width and number of hidden layers of g_c and g_f.
        sh_degree: SH degree of the fields it was trained on (recorded only: the architecture is the same
            for every degree, the colour values of the field depend on it).
        activation: "relu", "silu" or "gelu".
        detach_points: feed g_f the decoded points detached, so the colour loss never bends geometry.
        pooling: "max" (PointNet's max-pool) or "max+mean" (max- and mean-pooled features side by side).
            The mean keeps quantities spread evenly over the cloud, such as a field's colour and opacity,
            linear in the pooled vector; with the max-pool alone the encoder was measured to carry DC colour
            no better than a linear probe's MAE 0.025 (see docs/VAE.md).
        colour_input: what the encoder reads of the colour. "rgb": each point's rgb (SH + 0.5 at its direction)
            and opacity, 7 channels. "sh": also, per point, its view-dependent colour (rgb minus the cloud's
            mean rgb) times every SH basis function of bands 1..``sh_degree`` at the point's direction
            (:func:`view_colour_features`, 3 (K - 1) more channels): the mean of these over the template is
            the band 1-3 SH coefficients / 4 pi, which a PointNet on rgb alone would have to learn to form
            from products of colour and direction. The extra channels are standardised by their own BatchNorm
            (they are ~10x smaller than the coordinates). "sh+mean": as "sh", and their mean over the points
            (the coefficients themselves, standardised by a BatchNorm) goes straight to the latent heads beside
            the pooled features, a linear path from the field's band 1-3 colour to the latent. At SH degree 0
            all three are the same network.
        colour_head: how g_f decodes colour. "points": a per-point MLP ``(direction or point, z) -> rgb,
            opacity``, whose colours the inversion fits with SH by least squares. "sh" (needs
            ``geometry="affine"``): an MLP ``z -> (SH coefficients (K, 3), opacity)`` and the colour of point i
            is their SH evaluated at its direction ``Q t_i``, + 0.5: every decoded cloud is an exact field of
            a Gaussian of degree ``sh_degree``, which the inversion reads back exactly.
        geometry: how g_c deforms the template. "mlp": a per-point MLP ``(t_i, z) -> x_i`` (the paper's
            implicit decoder), g_f then reads the decoded points. "affine": an MLP ``z -> A`` (3x3) and
            ``x_i = A t_i``, so every decoded cloud is an exact ellipsoid sampled like the field (the
            inversion reads it without error), and g_f reads the world-frame sampling direction ``Q t_i``
            (Q: orthogonal polar factor of A) instead of the point: colour as a function of direction,
            which stays well conditioned for flat splats. Measured in docs/VAE.md.

    ``forward`` input / output: clouds (B, P, 7) = xyz, rgb, opacity.
    """

    kind = "sfvae"

    def __init__(
        self,
        latent_dim: int = 32,
        n_points: int = 144,
        encoder_widths: Sequence[int] = (64, 128, 256),
        decoder_width: int = 256,
        decoder_depth: int = 2,
        sh_degree: int = 0,
        activation: str = "relu",
        detach_points: bool = True,
        pooling: str = "max",
        geometry: str = "mlp",
        colour_input: str = "rgb",
        colour_head: str = "points",
    ) -> None:
        super().__init__()
        n_sh = num_sh_coeffs(sh_degree)
        if pooling not in ("max", "max+mean"):
            raise ValueError(f"pooling must be 'max' or 'max+mean', got {pooling!r}")
        if geometry not in GEOMETRIES:
            raise ValueError(f"geometry must be one of {', '.join(GEOMETRIES)}, got {geometry!r}")
        if colour_input not in COLOUR_INPUTS:
            raise ValueError(f"colour_input must be one of {', '.join(COLOUR_INPUTS)}, got {colour_input!r}")
        if colour_head not in COLOUR_HEADS:
            raise ValueError(f"colour_head must be one of {', '.join(COLOUR_HEADS)}, got {colour_head!r}")
        if colour_head == "sh" and geometry != "affine":
            raise ValueError("colour_head='sh' needs geometry='affine' (the directions Q t_i of the decoded points)")
        self._config = {
            "kind": self.kind, "latent_dim": latent_dim, "n_points": n_points,
            "encoder_widths": list(encoder_widths), "decoder_width": decoder_width,
            "decoder_depth": decoder_depth, "sh_degree": sh_degree, "activation": activation,
            "detach_points": detach_points, "pooling": pooling, "geometry": geometry,
            "colour_input": colour_input, "colour_head": colour_head,
        }
        self.latent_dim = latent_dim
        self.n_points = n_points
        self.sh_degree = sh_degree
        self.detach_points = detach_points
        self.colour_input = colour_input
        self.colour_head = colour_head
        layers: list[nn.Module] = []
        n_view = 3 * (n_sh - 1) if colour_input != "rgb" else 0
        c_in = 7 + n_view
        self.input_channels = c_in
        if n_view:
            self.view_norm = nn.BatchNorm1d(n_view)
        self.view_mean_norm = nn.BatchNorm1d(n_view) if n_view and colour_input == "sh+mean" else None
        for w in encoder_widths:
            layers += [nn.Linear(c_in, w), nn.BatchNorm1d(w), _activation(activation)]
            c_in = w
        # Linear on (B*P, C) rows is PointNet's 1x1 Conv1d without the layout copies (1.5x faster on CPU).
        self.point_net = nn.Sequential(*layers)
        self._register_load_state_dict_pre_hook(_squeeze_conv_weights)
        self.pooling = pooling
        pooled = (2 * c_in if pooling == "max+mean" else c_in) + (n_view if self.view_mean_norm is not None else 0)
        self.head_mu = nn.Linear(pooled, latent_dim)
        self.head_logvar = nn.Linear(pooled, latent_dim)
        # Persistent buffer: a checkpoint keeps its template even if sphere_template's layout changes.
        self.register_buffer("template", sphere_template(n_points).float())
        self.geometry = geometry
        if geometry == "affine":
            self.g_c: nn.Module = _AffineHead(latent_dim, decoder_width, decoder_depth, activation)
        else:
            self.g_c = _TemplateMLP(latent_dim, decoder_width, decoder_depth, 3, activation)
        if colour_head == "sh":
            # (K, 3) SH coefficients and one opacity per Gaussian
            self.g_f: nn.Module = _LatentMLP(latent_dim, decoder_width, decoder_depth, 3 * n_sh + 1, activation)
        else:
            self.g_f = _TemplateMLP(latent_dim, decoder_width, decoder_depth, 4, activation)

    @property
    def config(self) -> dict:
        return dict(self._config)

    @classmethod
    def from_config(cls, config: dict) -> SFVAE:
        cfg = {k: v for k, v in config.items() if k != "kind"}
        return cls(**cfg)

    def encoder_input(self, field: Field) -> Tensor:
        """The encoder's (B, P, ``input_channels``) float32 input for a field: its cloud (xyz, rgb, opacity),
        plus :func:`view_colour_features` with ``colour_input="sh"``, computed in the field's dtype (float64 for
        sampled fields: thin splats keep their directions) before the cast."""
        cloud = field.cloud()
        if self.input_channels > 7:
            cloud = torch.cat([cloud, view_colour_features(field, self.sh_degree).to(cloud)], -1)
        return cloud.float()

    def encode(self, cloud: Tensor) -> tuple[Tensor, Tensor]:
        """cloud (B, P, ``input_channels``) (see :meth:`encoder_input`) -> mu (B, D), logvar (B, D)."""
        b, p, c = cloud.shape
        rows = cloud.reshape(b * p, c)
        if c > 7:
            rows = torch.cat([rows[:, :7], self.view_norm(rows[:, 7:])], 1)
        h = self.point_net(rows).reshape(b, p, -1)
        h = torch.cat([h.amax(1), h.mean(1)], 1) if self.pooling == "max+mean" else h.amax(1)  # permutation-invariant
        if self.view_mean_norm is not None:  # 4 pi times this mean is the band 1-3 SH of a sampled field
            h = torch.cat([h, self.view_mean_norm(cloud[..., 7:].mean(1))], 1)
        return self.head_mu(h), self.head_logvar(h).clamp(*LOGVAR_RANGE)

    def decode(self, z: Tensor) -> Tensor:
        """z (B, D) -> cloud (B, P, 7); point i is the deformation of template point i."""
        return self._decode(z, with_sh=False)[0]

    def decode_with_sh(self, z: Tensor) -> tuple[Tensor, Tensor]:
        """z (B, D) -> (cloud (B, P, 7), SH (B, K, 3)): the decoded cloud and the SH coefficients of its colour
        as a function of direction, differentiable in the colours. ``colour_head="sh"``: the head's
        coefficients; ``"points"``: the least-squares fit of the decoded colours at the directions ``Q t_i``,
        which on the template (a 7-design) is exactly ``4 pi mean_i (c_i - 0.5) Y(Q t_i)`` and what
        :func:`splatfield.field.invert` returns. Needs ``geometry="affine"``."""
        if self.geometry != "affine":
            raise ValueError("decode_with_sh needs geometry='affine' (the directions Q t_i of the decoded points)")
        cloud, sh = self._decode(z, with_sh=True)
        return cloud, sh  # type: ignore[return-value]

    def _decode(self, z: Tensor, with_sh: bool) -> tuple[Tensor, Tensor | None]:
        sh = None
        if self.geometry == "affine":
            a = self.g_c(z)
            # float32 even under bf16 autocast: a flat splat's thin coordinate would drown in bf16 rounding
            a = a.float() if a.dtype in (torch.bfloat16, torch.float16) else a
            with torch.autocast(z.device.type, enabled=False):
                points = self.template @ a.transpose(1, 2)
                # Q t with Q the orthogonal polar factor of A (= R P for A = R S P): the world-frame direction of
                # the template point that A t is, i.e. the direction the field's colour was sampled at
                q = orthogonal_polar_factor(a.detach() if self.detach_points else a)
                directions = self.template @ q.transpose(1, 2)
            if self.colour_head == "sh":
                out = self.g_f(z)
                sh = out[:, :-1].reshape(len(z), -1, 3).float()
                with torch.autocast(z.device.type, enabled=False):
                    basis = sh_basis(self.sh_degree, directions.detach())  # (B, P, K); the directions carry
                    rgb = torch.bmm(basis, sh) + 0.5                          # no gradient either way
                opacity = out[:, -1:].float().unsqueeze(1).expand(-1, self.n_points, 1)
                feats = torch.cat([rgb, opacity], -1)
            else:
                feats = self.g_f(directions, z)
                if with_sh:
                    with torch.autocast(z.device.type, enabled=False):
                        basis = sh_basis(self.sh_degree, directions.detach())
                        sh = (4 * math.pi / self.n_points) * basis.transpose(1, 2) @ (feats[..., :3].float() - 0.5)
        else:
            points = self.g_c(self.template, z)
            feats = self.g_f(points.detach() if self.detach_points else points, z)
        dtype = torch.promote_types(points.dtype, feats.dtype)
        return torch.cat([points.to(dtype), feats.to(dtype)], -1), sh

    def forward(self, cloud: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        mu, logvar = self.encode(cloud)
        return self.decode(reparameterise(mu, logvar, self.training)), mu, logvar


# ---------------------------------------------------------------------------------------------- ParamVAE
_LOG_SCALE_UNIT = 4.0  # relative log-scales span about [-8, 0]; dividing by 4 gives O(1) features
_OPACITY_EPS = 1e-6


def _mlp_vae_params(n_features: int, width: int, latent_dim: int, depth: int) -> int:
    hidden = (depth - 1) * (width * width + width)
    encoder = n_features * width + width + hidden + 2 * (width * latent_dim + latent_dim)
    decoder = latent_dim * width + width + hidden + width * n_features + n_features
    return encoder + decoder


def default_sfvae_params() -> int:
    """Parameter count of the default :class:`SFVAE` (the capacity ParamVAE matches by default)."""
    enc_w, d, w = (64, 128, 256), 32, 256
    count, c_in = 0, 7
    for c in enc_w:
        count += c_in * c + c + 2 * c  # conv + BatchNorm affine
        c_in = c
    count += 2 * (c_in * d + d)
    per_decoder = 3 * w + d * w + w + (w * w + w)
    count += per_decoder + w * 3 + 3 + per_decoder + w * 4 + 4
    return count


class ParamVAE(nn.Module):
    """Parametric baseline: an MLP VAE on a Gaussian's parameters without position.

    Representation (B, F), F = 4 + 3 + 1 + 3K, all features O(1):

    * unit quaternion (4), canonical among the equivalent ones (see :func:`canonical_rotation`) when
      ``canonical`` (default): without it MSE would punish equivalent rotations;
    * log-scales relative to the largest one, divided by 4 (3); the largest log-scale is stored beside
      the latent exactly like the SF-VAE's field size, so both models get the same side information;
    * opacity as ``2 sigmoid(logit) - 1`` (default) or ``logit / 5`` (1);
    * SH coefficients raw, flattened (3K): the real SH basis is orthonormal, so MSE on them is the L2
      error of the colour over the sphere.

    Args:
        sh_degree: fixes F (unlike the SF-VAE, the architecture depends on it).
        latent_dim: D.
        hidden_width: None picks the width whose parameter count best matches ``target_params``
            (default: the default SF-VAE's), so the comparison is at equal capacity.
        depth: hidden layers in the encoder and in the decoder.
    """

    kind = "param"

    def __init__(
        self,
        sh_degree: int = 0,
        latent_dim: int = 32,
        hidden_width: int | None = None,
        depth: int = 2,
        activation: str = "relu",
        opacity: str = "sigmoid",
        canonical: bool = True,
        target_params: int | None = None,
    ) -> None:
        super().__init__()
        if opacity not in ("sigmoid", "logit"):
            raise ValueError(f"opacity must be 'sigmoid' or 'logit', got {opacity!r}")
        self.sh_degree = sh_degree
        self.n_sh = num_sh_coeffs(sh_degree)
        self.n_features = 8 + 3 * self.n_sh
        self.latent_dim = latent_dim
        self.opacity = opacity
        self.canonical = canonical
        if hidden_width is None:
            target = target_params or default_sfvae_params()
            hidden_width = min(range(16, 4097), key=lambda w: abs(
                _mlp_vae_params(self.n_features, w, latent_dim, depth) - target))
        self._config = {
            "kind": self.kind, "sh_degree": sh_degree, "latent_dim": latent_dim,
            "hidden_width": hidden_width, "depth": depth, "activation": activation, "opacity": opacity,
            "canonical": canonical,
        }

        def mlp(d_in: int, d_out: int) -> nn.Sequential:
            layers: list[nn.Module] = []
            for i in range(depth):
                layers += [nn.Linear(d_in if i == 0 else hidden_width, hidden_width), _activation(activation)]
            layers.append(nn.Linear(hidden_width, d_out))
            return nn.Sequential(*layers)

        self.encoder = mlp(self.n_features, 2 * latent_dim)
        self.decoder = mlp(latent_dim, self.n_features)

    @property
    def config(self) -> dict:
        return dict(self._config)

    @classmethod
    def from_config(cls, config: dict) -> ParamVAE:
        return cls(**{k: v for k, v in config.items() if k != "kind"})

    # --------------------------------------------------------------------------- representation
    def represent(self, splats: Splats) -> tuple[Tensor, Tensor]:
        """Splats (N) -> representation (N, F) and log_size (N,) (the largest log-scale)."""
        if splats.sh_degree != self.sh_degree:
            splats = splats.with_sh_degree(self.sh_degree)
        if self.canonical:
            q, ls = canonical_rotation(splats.quats, splats.log_scales)
        else:
            q = torch.nn.functional.normalize(splats.quats, dim=-1)
            q = torch.where(q[:, :1] < 0, -q, q)
            ls = splats.log_scales
        log_size = ls.amax(-1)
        rel = (ls - log_size[:, None]) / _LOG_SCALE_UNIT
        logit = splats.opacity_logits.clamp(-20.0, 20.0)  # +-inf (opacity exactly 1 / 0) stays finite
        op = 2 * torch.sigmoid(logit) - 1 if self.opacity == "sigmoid" else logit / 5.0
        rep = torch.cat([q, rel, op[:, None], splats.sh.reshape(len(splats), -1)], -1)
        return rep, log_size

    def to_splats(self, rep: Tensor, centers: Tensor, log_size: Tensor) -> Splats:
        """Representation (N, F), centres (N, 3), log_size (N,) -> Splats."""
        q = torch.nn.functional.normalize(rep[:, :4], dim=-1)
        log_scales = rep[:, 4:7] * _LOG_SCALE_UNIT + log_size[:, None]
        if self.opacity == "sigmoid":
            o = ((rep[:, 7] + 1) / 2).clamp(_OPACITY_EPS, 1 - _OPACITY_EPS)
            logit = torch.log(o) - torch.log1p(-o)
        else:
            logit = rep[:, 7] * 5.0
        sh = rep[:, 8:].reshape(len(rep), self.n_sh, 3)
        return Splats(means=centers, quats=q, log_scales=log_scales, opacity_logits=logit, sh=sh)

    # --------------------------------------------------------------------------- VAE
    def encode(self, rep: Tensor) -> tuple[Tensor, Tensor]:
        """rep (B, F) -> mu (B, D), logvar (B, D)."""
        mu, logvar = self.encoder(rep).chunk(2, dim=-1)
        return mu, logvar.clamp(*LOGVAR_RANGE)

    def decode(self, z: Tensor) -> Tensor:
        """z (B, D) -> rep (B, F)."""
        return self.decoder(z)

    def forward(self, rep: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        mu, logvar = self.encode(rep)
        return self.decode(reparameterise(mu, logvar, self.training)), mu, logvar


def model_from_config(config: dict) -> SFVAE | ParamVAE:
    """Build an untrained model from its ``config`` (dispatches on ``config["kind"]``)."""
    kind = config.get("kind")
    if kind == SFVAE.kind:
        return SFVAE.from_config(config)
    if kind == ParamVAE.kind:
        return ParamVAE.from_config(config)
    raise ValueError(f"unknown model kind {kind!r}; expected {SFVAE.kind!r} or {ParamVAE.kind!r}")


def count_parameters(model: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)


__all__ = ["SFVAE", "ParamVAE", "count_parameters", "default_sfvae_params",
           "model_from_config", "reparameterise", "view_colour_features"]
