"""``fit``: posed photos -> a 3DGS scene, on every core of a CPU (numba rasteriser) or on CUDA (gsplat).

One step: draw the next training view (a new random order every epoch), render it at the step's
coarse-to-fine level and SH degree, take the loss (1 - w) L1 + w (1 - SSIM) (+ the strategy's regulariser),
backpropagate, take an Adam step, then let the strategy add, move or remove Gaussians.

``fit(dataset, config, out_dir)`` writes into ``out_dir``::

    config.json         the FitConfig (a resumed fit must match it but for runtime fields)
    cameras.json        every view's camera at the training resolution (splatfield camera JSON, world frame)
    split.json          the names of the training and test views
    log.csv             one row per logged step: loss, PSNR, splat count, resolution, time shares
    checkpoints/        step-NNNNNNN.safetensors (see :mod:`splatfield.fit.checkpoint`); latest.json
    eval.json           final scores on the test and training views
    report.md           the report, with curves.png and test_views.png

Every random draw comes from one seeded generator whose state is checkpointed, so a fit resumed after an
interruption (Ctrl-C, or SIGKILL at any moment) ends with the same scene, bit for bit, as an uninterrupted
one (same machine, same thread count).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from .._atomic import atomic_write
from .._runlog import CsvLog, InterruptAtStepEnd
from ..errors import ConfigMismatchError, SplatfieldError
from ..io.cameras import save_cameras
from ..metrics import ssim
from ..render import render
from ..splats import Splats
from .checkpoint import load_checkpoint, save_checkpoint
from .config import RUNTIME_FIELDS, FitConfig
from .dataset import Dataset, split_views
from .exposure import ExposureCompensation
from .images import ViewImages, uniform_background
from .init import (
    WorldFrame,
    initial_splats,
    photo_colours,
    points_box,
    shell_points,
    silhouette_masks,
    visual_hull_points,
)
from .params import GaussianParameters
from .strategy import StepInfo, Strategy

SCENE_SCALE = 1.1  # the 3DGS scene extent: 1.1 x the camera radius, which the fitting frame makes 1
LOG_COUNTS = ("relocated", "added", "cloned", "split", "pruned")  # strategy actions, summed between log rows


class FitDivergedError(SplatfieldError):
    """The loss of a fit became NaN or infinite."""


@dataclass
class StepStats:
    """What a step reports to the progress callback."""

    step: int
    iterations: int
    loss: float
    psnr: float
    n_splats: int
    level: int
    sh_degree: int
    width: int
    height: int
    forward_s: float
    backward_s: float
    optim_s: float


@dataclass
class _Setup:
    config: FitConfig
    device: torch.device
    train: list[int]
    test: list[int]
    images: ViewImages
    frame: WorldFrame
    background: tuple[float, float, float] | None


def _setup(dataset: Dataset, config: FitConfig) -> _Setup:
    device = config.resolved_device()
    train, test = split_views(dataset, config.test_every, config.test_views)
    downscale, max_side = config.resolution()
    images = ViewImages(dataset, downscale, max_side)
    frame = WorldFrame.of_cameras([dataset.cameras[i] for i in train])
    bg = config.background_colour()
    if bg is None and not images.has_alpha(train[0]):
        raise ValueError("background 'random' needs photos with an alpha channel; these have none (use black, "
                         "white or r,g,b: the colour behind the subject in the photos)")
    return _Setup(config, device, train, test, images, frame, bg)


def _initial_tensors(dataset: Dataset, s: _Setup, strategy: Strategy, generator: torch.Generator) -> dict:
    config = s.config
    budget = config.max_splats if strategy.name == "mcmc" else None
    use_points = config.init == "points" or (config.init == "auto" and dataset.points is not None)
    if use_points:
        if dataset.points is None:
            raise ValueError("init 'points' needs a dataset with sparse points (COLMAP points3D)")
        means = s.frame.points(dataset.points)
        colours = dataset.point_colors.astype(np.float64) / 255.0
        if budget is not None and len(means) > budget:
            keep = torch.randperm(len(means), generator=generator)[:budget].sort().values.numpy()
            means, colours = means[keep], colours[keep]
        top_up = config.init_splats - len(means) if budget is not None and config.init_top_up else 0
        if top_up > 0:  # MCMC fills its budget by copying: start it with enough Gaussians where SfM found the scene
            cams = [s.frame.camera(s.images.camera(i)) for i in s.train]
            extra = visual_hull_points(cams, min(top_up, budget - len(means)), generator, box=points_box(means))
            ref = s.background or (0.0, 0.0, 0.0)
            means = np.concatenate([means, extra])
            colours = np.concatenate([colours, photo_colours(extra, s.images, s.train, cams, ref)])
    else:
        n = config.init_splats if budget is None else min(config.init_splats, budget)
        cams = [s.frame.camera(s.images.camera(i)) for i in s.train]
        ref = s.background or (0.0, 0.0, 0.0)
        masks = silhouette_masks(s.images, s.train, ref) if uniform_background(s.images, s.train, ref) else None
        means = visual_hull_points(cams, n, generator, masks)
        colours = photo_colours(means, s.images, s.train, cams, ref)
    n_shell = config.init_shell if budget is None else min(config.init_shell, budget - len(means))
    if use_points and n_shell > 0:  # the far background the sparse points miss
        cams = [s.frame.camera(s.images.camera(i)) for i in s.train]
        reach = float(np.abs(np.concatenate(points_box(means))).max())
        shell = shell_points(cams, n_shell, config.shell_radius * max(1.0, reach), generator)
        means = np.concatenate([means, shell])
        colours = np.concatenate([colours, photo_colours(shell, s.images, s.train, cams, s.background or (0.0,) * 3)])
    return initial_splats(means, colours, config.sh_degree, strategy.initial_opacity(),
                          strategy.initial_scale_factor())


def _lrs(config: FitConfig) -> dict[str, float]:
    return {"means": config.lr_means * SCENE_SCALE, "quats": config.lr_quats, "log_scales": config.lr_scales,
            "opacity_logits": config.lr_opacities, "sh_dc": config.lr_sh_dc, "sh_rest": config.lr_sh_rest}


def _check_resumable(saved: dict, config: FitConfig, dataset: Dataset, s: _Setup, out_dir: Path) -> None:
    # a field the checkpoint's config lacks did not exist when it was written: that fit ran at its default
    mine, theirs = config.to_dict(), {**FitConfig().to_dict(), **saved["config"]}
    diff = sorted(k for k in mine if k not in RUNTIME_FIELDS and mine[k] != theirs.get(k))
    if diff:
        raise ConfigMismatchError(f"cannot resume {out_dir}: the config differs in {', '.join(diff)} "
                                  f"(start over without --resume)")
    names = [dataset.cameras[i].name for i in s.train]
    if saved["train_views"] != names:
        raise ConfigMismatchError(f"cannot resume {out_dir}: the dataset's training views differ from the "
                                  f"checkpoint's (start over without --resume)")


def _progress_bar(enabled: bool):
    from rich import progress as rp
    from rich.console import Console

    return rp.Progress(rp.TextColumn("[bold]fit"), rp.BarColumn(), rp.MofNCompleteColumn(),
                       rp.TextColumn("{task.fields[info]}"), rp.TimeElapsedColumn(), rp.TimeRemainingColumn(),
                       console=Console(stderr=True), disable=not enabled)


def _write_run_files(out_dir: Path, config: FitConfig, dataset: Dataset, s: _Setup) -> None:
    with atomic_write(out_dir / "config.json", "w") as f:
        json.dump(config.to_dict(), f, indent=1)
    save_cameras(s.images.cameras, out_dir / "cameras.json")
    with atomic_write(out_dir / "split.json", "w") as f:
        json.dump({"train": [dataset.cameras[i].name for i in s.train],
                   "test": [dataset.cameras[i].name for i in s.test]}, f, indent=1)


def fit(dataset: Dataset, config: FitConfig | None = None, out_dir: str | Path | None = None,
        progress: bool = True, resume: bool = False, stop_after: int | None = None,
        on_step: Callable[[StepStats], None] | None = None) -> Splats:
    """Fit a 3DGS scene to ``dataset``'s training views.

    Args:
        dataset: posed photos (:func:`splatfield.fit.load_dataset`).
        config: the settings (defaults: :class:`FitConfig`; the device's defaults are filled in, see
            :meth:`FitConfig.resolved`).
        out_dir: where logs, checkpoints, the evaluation and the report go (module docstring); None keeps
            nothing (no checkpoints, no report).
        progress: show a progress bar with loss, PSNR and splat count.
        resume: continue from the checkpoint in ``out_dir`` (its config must match but for runtime fields);
            without a checkpoint there, start afresh. Without ``resume`` an earlier fit there is replaced.
        stop_after: stop after this step with a checkpoint, as if interrupted (time-sliced fits, tests).
        on_step: called after every step with its :class:`StepStats`.

    Returns:
        The fitted Gaussians in the dataset's world frame (at ``stop_after``: the current ones).

    Raises:
        ConfigMismatchError: resuming with another config or dataset.
        FitDivergedError: the loss became NaN or infinite.
    """
    config = config or FitConfig()
    config = config.resolved(config.resolved_device())
    s = _setup(dataset, config)
    strategy = config.make_strategy(SCENE_SCALE)
    generator = torch.Generator().manual_seed(config.seed)
    out = Path(out_dir) if out_dir is not None else None
    saved = load_checkpoint(out) if (out is not None and resume) else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        if saved is None:  # a fresh fit: nothing of an earlier one may pass for this one's
            for p in [*(out / "checkpoints").glob("step-*.safetensors"), out / "latest.json", out / "eval.json"]:
                p.unlink(missing_ok=True)

    order = torch.zeros(len(s.train), dtype=torch.int64)
    if saved is None:
        params = GaussianParameters(_initial_tensors(dataset, s, strategy, generator), _lrs(config), s.device)
        step, elapsed_before = 0, 0.0
    else:
        step, tensors, meta = saved
        _check_resumable(meta, config, dataset, s, out)  # type: ignore[arg-type]
        params = GaussianParameters({k: tensors[f"param.{k}"] for k in ("means", "quats", "log_scales",
                                     "opacity_logits", "sh_dc", "sh_rest")}, _lrs(config), s.device)
        params.load_state_tensors(tensors)
        strategy.load_state_tensors({k[len("strategy."):]: v for k, v in tensors.items()
                                     if k.startswith("strategy.")})
        generator.set_state(tensors["rng"])
        order = tensors["view_order"].clone()
        elapsed_before = float(meta["elapsed_s"])
    exposure = ExposureCompensation(len(s.train), s.device, config.lr_exposure) if config.exposure else None
    if exposure is not None and saved is not None:
        exposure.load_state_tensors({k[len("exposure."):]: v for k, v in tensors.items() if k.startswith("exposure.")})

    log = None
    if out is not None:
        _write_run_files(out, config, dataset, s)
        log = CsvLog(out / "log.csv", step if saved is not None else None)
    end = config.iterations if stop_after is None else min(config.iterations, stop_after)

    def checkpoint() -> None:
        if out is None:
            return
        tensors = params.state_tensors()
        tensors.update({f"strategy.{k}": v for k, v in strategy.state_tensors().items()})
        if exposure is not None:
            tensors.update({f"exposure.{k}": v for k, v in exposure.state_tensors().items()})
        tensors["rng"] = generator.get_state()
        tensors["view_order"] = order.clone()
        meta = {"step": step, "elapsed_s": time.perf_counter() - t0, "config": config.to_dict(),
                "train_views": [dataset.cameras[i].name for i in s.train]}
        save_checkpoint(out, step, tensors, meta, config.keep_checkpoints, [log] if log else [])

    s.images.preload(s.train)  # a bad photo fails now, not hours in
    since_log: dict[str, int] = {}  # what the strategy did since the last log row
    bar = _progress_bar(progress)
    t0 = time.perf_counter() - elapsed_before
    with InterruptAtStepEnd() as interrupt, bar:
        task = bar.add_task("fit", total=config.iterations, completed=step, info="")
        while step < end:
            if step % len(s.train) == 0:
                order = torch.randperm(len(s.train), generator=generator)
            stats, counts = _train_step(params, strategy, exposure, s, step, int(order[step % len(s.train)]),
                                        generator)
            for k, v in counts.items():
                since_log[k] = since_log.get(k, 0) + v
            step += 1
            if on_step is not None:
                on_step(stats)
            info = (f"loss {stats.loss:.4f}  PSNR {stats.psnr:.2f} dB  {stats.n_splats:,} splats  "
                    f"{stats.width}x{stats.height}")
            bar.update(task, completed=step, info=info)
            interrupted = interrupt.pending  # read once: see splatfield.vae.train
            commit = step % config.checkpoint_every == 0 or step == end or interrupted
            # a checkpointed step is always logged: the counts summed since the last row are not checkpointed
            if log is not None and (step % config.log_every == 0 or commit):
                row = {"step": step, "loss": stats.loss, "psnr": stats.psnr, "n_splats": stats.n_splats,
                       "sh_degree": stats.sh_degree, "level": stats.level, "width": stats.width,
                       "height": stats.height, "lr_means": params.lr("means"),
                       **{k: since_log.get(k, 0) for k in LOG_COUNTS}, "test_psnr": "",
                       "forward_s": round(stats.forward_s, 5), "backward_s": round(stats.backward_s, 5),
                       "optim_s": round(stats.optim_s, 5), "elapsed_s": round(time.perf_counter() - t0, 3)}
                if config.eval_every and s.test and step % config.eval_every == 0:
                    row["test_psnr"] = _test_psnr(params, s)
                log.write(row)
                since_log = {}
            if commit:
                checkpoint()
            if interrupted:
                raise KeyboardInterrupt
    elapsed = time.perf_counter() - t0
    local = params.detached_splats().to("cpu")
    if out is not None and step == config.iterations:
        from .report import write_outputs

        write_outputs(out, dataset, s.images, s.frame, local, s.train, s.test, s.background or (0.0, 0.0, 0.0),
                      config, strategy.name, elapsed)
    return s.frame.splats_to_world(local)


def _test_psnr(params: GaussianParameters, s: _Setup) -> float:
    from .evaluate import render_views

    bg = s.background or (0.0, 0.0, 0.0)
    pairs = render_views(params.detached_splats().to("cpu"), s.images, s.frame, s.test, bg)
    mse = [float((a - b).square().mean()) for a, b in pairs]
    return round(float(np.mean([-10 * math.log10(max(m, 1e-20)) for m in mse])), 4)


def _train_step(params: GaussianParameters, strategy: Strategy, exposure: ExposureCompensation | None, s: _Setup,
                step: int, view: int, generator: torch.Generator) -> tuple[StepStats, dict[str, int]]:
    config = s.config
    t_start = time.perf_counter()
    lr = config.lr_means_at(step, SCENE_SCALE)
    params.set_lr("means", lr)
    level, degree = config.level(step), config.sh_degree_at(step)
    index = s.train[view]
    cam = s.frame.camera(s.images.camera(index, level))
    bg = torch.rand(3, generator=generator) if s.background is None else torch.tensor(s.background)
    target = s.images.target(index, bg, level).to(s.device)

    rendered = render(params.splats(degree), cam, background=bg.to(s.device))
    if strategy.needs_means2d_grad:
        rendered.means2d.retain_grad()
    rgb = rendered.rgb if exposure is None else exposure.apply(rendered.rgb, view)
    l1 = (rgb - target).abs().mean()
    loss = (1 - config.ssim_weight) * l1
    if config.ssim_weight > 0:
        loss = loss + config.ssim_weight * (1 - ssim(rgb, target))
    reg = strategy.regulariser(params)
    if reg is not None:
        loss = loss + reg
    if not torch.isfinite(loss):
        raise FitDivergedError(f"the loss became {float(loss)} at step {step + 1}; lower the learning rates or "
                               f"check the photos and cameras")
    t_forward = time.perf_counter()
    loss.backward()
    t_backward = time.perf_counter()
    params.step()
    if exposure is not None:
        exposure.step()
        exposure.zero_grad()
    info = StepInfo(rendered.means2d.grad if strategy.needs_means2d_grad else None, rendered.radii,
                    cam.width, cam.height, lr)
    counts = strategy.after_step(params, step, info, generator)
    params.zero_grad()
    t_end = time.perf_counter()
    with torch.no_grad():
        mse = float((rgb.detach() - target).square().mean())
    stats = StepStats(step + 1, config.iterations, float(loss.detach()), -10 * math.log10(max(mse, 1e-20)),
                      len(params), level, degree, cam.width, cam.height, t_forward - t_start,
                      t_backward - t_forward, t_end - t_backward)
    return stats, counts
