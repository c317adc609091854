"""Everything that defines a fit: the reference optimiser recipe (graphdeco / gsplat ``simple_trainer``) and the
choices for a CPU (MCMC with a fixed budget, coarse-to-fine resolution)."""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass

import torch

from .strategy import DefaultStrategy, MCMCStrategy, Strategy

STRATEGIES = ("auto", "mcmc", "default")
DEVICES = ("auto", "cpu", "cuda")
BACKGROUNDS = ("black", "white", "random")
INITS = ("auto", "points", "random")
# reference schedule lengths, for a run of REFERENCE_ITERATIONS steps (the default on CUDA)
REFERENCE_ITERATIONS = 30_000
CPU_ITERATIONS = 3000  # the default on a CPU: a capture at the default resolution fits in under 30 minutes here
_REFINE_STOP = {"default": 15_000, "mcmc": 25_000}
# fields that may change between an interrupted fit and its resumption without changing its path
RUNTIME_FIELDS = ("checkpoint_every", "keep_checkpoints", "log_every", "eval_every")


@dataclass
class FitConfig:
    """A fit's settings; flat fields, so that each maps to one CLI option.

    Length: ``iterations`` steps (None: :data:`CPU_ITERATIONS` on a CPU, 30,000 on CUDA; see
    :meth:`resolved`). Resolution: ``downscale`` (divide the photos' size) or ``max_side`` (longest side in
    pixels, never up); neither: ``max_side`` = :attr:`DEFAULT_MAX_SIDE`. Split: ``test_every`` (every k-th
    view held out, 0 for none) or ``test_views`` (names).

    Optimiser (reference values): Adam, learning rates ``lr_means`` (times the scene scale, decayed
    exponentially to ``lr_means_final`` of it at the last step), ``lr_quats``, ``lr_scales``,
    ``lr_opacities``, ``lr_sh_dc`` and ``lr_sh_rest``; loss (1 - ``ssim_weight``) L1 + ``ssim_weight``
    (1 - SSIM); the SH degree rises by one every ``sh_interval`` steps up to ``sh_degree``. ``exposure``:
    learn a gain and offset per training photo and channel (:mod:`splatfield.fit.exposure`), at
    learning rate ``lr_exposure``.

    Densification: ``strategy`` "default" (clone / split / prune / reset, at most ``max_splats``), "mcmc"
    (budget ``max_splats``, grown by ``mcmc_growth`` per refinement) or "auto" (default; see
    :meth:`resolved_strategy`);
    ``refine_start`` / ``refine_every``; ``refine_stop`` None scales the reference's (15k of 30k steps for
    default, 25k for MCMC) to ``iterations``; ``reset_every`` (default strategy's opacity reset).

    Resolution schedule: coarse-to-fine starts at 1 / 2^``coarse_levels`` of the training resolution
    and doubles at evenly spaced steps until ``coarse_until`` x ``iterations``, full resolution after.

    Start: ``init`` "points" (the sparse points), "random" (``init_splats`` Gaussians sampled in the
    cameras' visual hull) or "auto" (points when the dataset has them); with MCMC and ``init_top_up``, fewer
    sparse points than ``init_splats`` are topped up with random ones in the points' robust bounds. From sparse
    points, ``init_shell`` more Gaussians start on a sphere of ``shell_radius`` x the points' reach (at least the
    camera radius) where a training camera sees it: the far background (walls, sky) that SfM rarely
    triangulates (0: none).
    ``background``: "black", "white", "random" (a new colour each step, for photos with alpha) or "r,g,b" in
    [0, 1].

    Run: ``seed``; ``device`` "auto" (CUDA with gsplat when present), "cpu" or "cuda";
    ``checkpoint_every`` / ``keep_checkpoints``; ``log_every``; ``eval_every`` (test-split PSNR during the
    fit; 0: only at the end).
    """

    DEFAULT_MAX_SIDE = 512

    iterations: int | None = None
    downscale: float | None = None
    max_side: int | None = None
    test_every: int = 8
    test_views: list[str] | None = None
    background: str = "black"

    lr_means: float = 1.6e-4
    lr_means_final: float = 0.01
    lr_quats: float = 1e-3
    lr_scales: float = 5e-3
    lr_opacities: float = 5e-2
    lr_sh_dc: float = 2.5e-3
    lr_sh_rest: float = 2.5e-3 / 20
    ssim_weight: float = 0.2
    exposure: bool = False
    lr_exposure: float = 2.5e-3
    sh_degree: int = 3
    sh_interval: int = 1000

    strategy: str = "auto"
    max_splats: int = 100_000
    mcmc_growth: float = 1.05
    refine_start: int = 500
    refine_every: int = 100
    refine_stop: int | None = None
    reset_every: int = 3000

    coarse_levels: int = 2
    coarse_until: float = 0.3

    init: str = "auto"
    init_splats: int = 30_000
    init_top_up: bool = True
    init_shell: int = 3000
    shell_radius: float = 3.0

    seed: int = 0
    device: str = "auto"
    checkpoint_every: int = 500
    keep_checkpoints: int = 2
    log_every: int = 10
    eval_every: int = 0


    def __post_init__(self) -> None:
        def need(ok: bool, what: str) -> None:
            if not ok:
                raise ValueError(what)

        need(self.iterations is None or self.iterations >= 1, f"iterations must be >= 1, got {self.iterations}")
        need(self.downscale is None or self.max_side is None, "give downscale or max_side, not both")
        need(self.strategy in STRATEGIES, f"strategy must be one of {', '.join(STRATEGIES)}, got {self.strategy!r}")
        need(self.device in DEVICES, f"device must be one of {', '.join(DEVICES)}, got {self.device!r}")
        need(self.init in INITS, f"init must be one of {', '.join(INITS)}, got {self.init!r}")
        need(0 <= self.sh_degree <= 3, f"sh_degree must be 0..3, got {self.sh_degree}")
        need(self.sh_interval >= 1, f"sh_interval must be >= 1, got {self.sh_interval}")
        need(self.max_splats >= 1, f"max_splats must be >= 1, got {self.max_splats}")
        need(self.init_splats >= 1, f"init_splats must be >= 1, got {self.init_splats}")
        need(self.init_shell >= 0, f"init_shell must be >= 0, got {self.init_shell}")
        need(self.shell_radius > 1, f"shell_radius must be > 1 (beyond the points), got {self.shell_radius}")
        need(self.mcmc_growth >= 1, f"mcmc_growth must be >= 1, got {self.mcmc_growth}")
        need(0 <= self.ssim_weight <= 1, f"ssim_weight must be in [0, 1], got {self.ssim_weight}")
        need(self.coarse_levels >= 0, f"coarse_levels must be >= 0, got {self.coarse_levels}")
        need(0 <= self.coarse_until <= 1, f"coarse_until must be in [0, 1], got {self.coarse_until}")
        need(self.checkpoint_every >= 1 and self.log_every >= 1, "checkpoint_every and log_every must be >= 1")
        need(self.test_every >= 0, f"test_every must be >= 0, got {self.test_every}")
        lrs = (self.lr_means, self.lr_quats, self.lr_scales, self.lr_opacities, self.lr_sh_dc, self.lr_sh_rest,
               self.lr_exposure)
        need(all(v >= 0 and math.isfinite(v) for v in lrs), "learning rates must be finite and >= 0")
        need(0 < self.lr_means_final <= 1, f"lr_means_final must be in (0, 1], got {self.lr_means_final}")
        self.background_colour()  # validates
        if self.test_views is not None:
            self.test_views = [str(v) for v in self.test_views]

    # ------------------------------------------------------------------ derived settings
    def resolved(self, device: torch.device) -> FitConfig:
        """This config with the device's defaults filled in: ``iterations`` (:data:`CPU_ITERATIONS` on a CPU,
        the reference's 30,000 on CUDA) and ``strategy``."""
        iterations = self.iterations
        if iterations is None:
            iterations = REFERENCE_ITERATIONS if device.type == "cuda" else CPU_ITERATIONS
        return dataclasses.replace(self, iterations=iterations, strategy=self.resolved_strategy())

    def resolved_device(self) -> torch.device:
        if self.device == "auto":
            from ..render._gsplat import gsplat_available

            return torch.device("cuda" if torch.cuda.is_available() and gsplat_available() else "cpu")
        if self.device == "cuda" and not torch.cuda.is_available():
            raise ValueError("device 'cuda' asked for, but torch sees no CUDA device")
        return torch.device(self.device)

    def resolved_strategy(self) -> str:
        """"auto" is the default strategy on every device: on the validation scenes, at 3000 steps on a CPU, it
        beat MCMC in held-out PSNR by 1.3 and 3.4 dB in half the time (docs/FIT.md, Validation)."""
        return "default" if self.strategy == "auto" else self.strategy

    def resolution(self) -> tuple[float | None, int | None]:
        """(downscale, max_side) with the default applied."""
        if self.downscale is None and self.max_side is None:
            return None, self.DEFAULT_MAX_SIDE
        return self.downscale, self.max_side

    def background_colour(self) -> tuple[float, float, float] | None:
        """The fixed background colour, or None for "random"."""
        named = {"black": (0.0, 0.0, 0.0), "white": (1.0, 1.0, 1.0), "random": None}
        if self.background in named:
            return named[self.background]
        try:
            vals = tuple(float(v) for v in self.background.split(","))
        except ValueError:
            vals = ()
        if len(vals) != 3 or any(not 0 <= v <= 1 for v in vals):
            raise ValueError(f"background must be black, white, random or r,g,b in [0, 1], got {self.background!r}")
        return vals  # type: ignore[return-value]

    def make_strategy(self, scene_scale: float) -> Strategy:
        name = self.resolved_strategy()
        stop = self.refine_stop
        if stop is None:
            stop = round(_REFINE_STOP[name] * self.iterations / REFERENCE_ITERATIONS)
        if name == "mcmc":
            return MCMCStrategy(max_splats=self.max_splats, growth=self.mcmc_growth, refine_start=self.refine_start,
                                refine_stop=stop, refine_every=self.refine_every)
        return DefaultStrategy(scene_scale=scene_scale, refine_start=self.refine_start, refine_stop=stop,
                               refine_every=self.refine_every, reset_every=self.reset_every,
                               max_splats=self.max_splats)

    def level(self, step: int) -> int:
        """The coarse-to-fine level (0: full training resolution) of ``step``."""
        if self.coarse_levels == 0:
            return 0
        end = self.coarse_until * self.iterations
        if step >= end:
            return 0
        return self.coarse_levels - int(step * self.coarse_levels // end)

    def sh_degree_at(self, step: int) -> int:
        return min(step // self.sh_interval, self.sh_degree)

    def lr_means_at(self, step: int, scene_scale: float) -> float:
        return self.lr_means * scene_scale * self.lr_means_final ** (step / self.iterations)

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> FitConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown FitConfig fields: {', '.join(unknown)}")
        return cls(**d)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)
