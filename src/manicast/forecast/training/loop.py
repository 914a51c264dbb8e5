"""The training loop: :func:`train` runs one recipe and writes its run directory.

The run is assembled once (:func:`_start_run`: the model by architecture name or from a base
checkpoint, the data, the DDP wrapper, the sampler and the optimizer), then each epoch is one pass of
optimizer steps (:func:`_train_epoch`), a validation (:func:`_finish_epoch`) and, on rank 0, a log
row and checkpoints (:func:`_record_epoch`).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch import nn
from tqdm.auto import tqdm

from manicast.data.episode import Episode
from manicast.forecast.checkpoint import (
    expected_for_windows,
    get_architecture,
    load_checkpoint,
    save_checkpoint,
    unwrap_model,
)
from manicast.forecast.training.augment import augment_windows
from manicast.forecast.training.config import RECIPE_NAMES, TrainConfig
from manicast.forecast.training.data import TrainingData, prepare_data
from manicast.forecast.training.distributed import (
    DistContext,
    all_sum,
    broadcast_object,
    setup_distributed,
    sync_buffers,
    wrap_for_ddp,
)
from manicast.forecast.training.loss import joint_weights
from manicast.forecast.training.recipes import RECIPES
from manicast.forecast.training.runlog import append_log, checkpoint_metadata, run_dir, write_config
from manicast.forecast.training.sampling import (
    Sampler,
    index_batches,
    make_sampler,
    set_iterations,
    stream_of,
)
from manicast.forecast.training.steps import objective, train_step, validate

logger = logging.getLogger(__name__)


@dataclass
class TrainResult:
    """What a run produced.

    Attributes:
        out_dir: the run directory.
        best_checkpoint: ``out_dir / "best.pt"`` (best validation loss).
        last_checkpoint: ``out_dir / "last.pt"`` (final epoch).
        best_epoch: 0-based epoch of ``best.pt``.
        best_val_loss_mm: its validation loss in millimetres.
        history: one dict per epoch (the rows of ``log.csv``).
        seconds: wall time of the run in seconds.
        config: the resolved config.
        num_train_windows: training windows.
        num_val_windows: validation windows.
        model: the trained network after the last epoch (bare module, eval mode, on the run's device).
        optimizer_steps: optimizer steps taken.
        windows_seen: training windows drawn per stream (``"all"``: ``P``, ``"transition"``: ``P_T``,
            ``"mixture"``: batches mixing both), summed over ranks.
    """

    out_dir: Path
    best_checkpoint: Path
    last_checkpoint: Path
    best_epoch: int
    best_val_loss_mm: float
    history: list[dict[str, float]]
    seconds: float
    config: TrainConfig
    num_train_windows: int
    num_val_windows: int
    model: nn.Module
    optimizer_steps: int = 0
    windows_seen: dict[str, int] = field(default_factory=dict)


def train(
    recipe: str | TrainConfig,
    data: str | Path | Sequence[Episode],
    out: str | Path | None = None,
    *,
    init: str | Path | None = None,
    read_options: Mapping[str, Any] | None = None,
    progress: bool = False,
    runs_root: str | Path = "runs",
) -> TrainResult:
    """Train one recipe and write its run directory.

    Writes ``config.json`` (the resolved config, data and environment), ``log.csv`` (one row per epoch:
    train and validation losses in mm), ``best.pt`` and ``last.pt`` (self-describing checkpoints).

    Args:
        recipe: a recipe name (paper defaults) or a resolved :class:`TrainConfig` (see
            :func:`~manicast.forecast.training.recipes.recipe_config`).
        data: a data directory for :func:`manicast.data.io.read_episodes` (a motion corpus for ``base``,
            CoMaD-format data for the others), or the episodes themselves.
        out: the run directory, new or empty; default ``runs_root/train-<recipe>/<UTC timestamp>/``.
        init: the base checkpoint of the fine-tuning recipes (required for them, refused for the others);
            it must match the joints, rates, history, horizon and heading of this run.
        read_options: keyword options of the reader.
        progress: show progress bars (rank 0 only).
        runs_root: root of default run directories.

    Returns:
        A :class:`TrainResult` (on every rank; files are written by rank 0).

    Raises:
        ValueError: for inconsistent settings, unusable data, a directory that holds files, or a
            checkpoint that does not fit.
    """
    config = RECIPES[recipe] if isinstance(recipe, str) and recipe in RECIPES else recipe
    if not isinstance(config, TrainConfig):
        raise ValueError(f"recipe: expected one of {RECIPE_NAMES} or a TrainConfig, found {recipe!r}")
    if config.from_base and init is None:
        raise ValueError(
            f"init: recipe {config.recipe} fine-tunes a base checkpoint: pass --init BASE.pt "
            "(train one with `manicast train base`) (got None)"
        )
    if not config.from_base and init is not None:
        raise ValueError(f"init: recipe {config.recipe} trains from random weights (got {str(init)!r})")
    ctx = setup_distributed(config.device)
    try:
        return _train(config, data, out, init, read_options, progress, runs_root, ctx)
    finally:
        if ctx.owns_group:
            dist.destroy_process_group()


@dataclass
class _Tensors:
    """The run's windows on its device: ``(N, T, J, 3)`` float32 metres, and the ``(J,)`` loss weights."""

    train_hist: torch.Tensor
    train_fut: torch.Tensor
    val_hist: torch.Tensor
    val_fut: torch.Tensor
    val_transition: torch.Tensor
    weights: torch.Tensor
    train_waist: torch.Tensor | None = None
    val_waist: torch.Tensor | None = None


@dataclass
class _Run:
    """Everything one run's epochs share, and what they have done so far."""

    config: TrainConfig
    ctx: DistContext
    model: nn.Module
    net: nn.Module
    bundle: TrainingData
    tensors: _Tensors
    sampler: Sampler
    iterations: list[int]
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.LRScheduler
    out_dir: Path
    metadata: dict[str, Any]
    history: list[dict[str, float]] = field(default_factory=list)
    best: tuple[float, int] = (math.inf, -1)
    seen: dict[str, int] = field(default_factory=lambda: {"all": 0, "transition": 0, "mixture": 0})
    total_steps: int = 0
    generator: torch.Generator = field(default_factory=torch.Generator)


def _train(
    config: TrainConfig,
    data: str | Path | Sequence[Episode],
    out: str | Path | None,
    init: str | Path | None,
    read_options: Mapping[str, Any] | None,
    progress: bool,
    runs_root: str | Path,
    ctx: DistContext,
) -> TrainResult:
    start = time.perf_counter()
    run = _start_run(config, data, out, init, read_options, runs_root, ctx)
    show = progress and ctx.is_main
    epochs_bar = tqdm(range(run.config.epochs), desc=f"train {config.recipe}", unit="epoch", disable=not show)
    for epoch in epochs_bar:
        t_epoch = time.perf_counter()
        lr = run.optimizer.param_groups[0]["lr"]
        train_sum, train_n = _train_epoch(run, epoch, show)
        row, val = _finish_epoch(run, epoch, lr, train_sum, train_n, time.perf_counter() - t_epoch)
        _record_epoch(run, epoch, row, val)
        epochs_bar.set_postfix(train=f"{row['train_loss_mm']:.1f}", val=f"{row['val_loss_mm']:.1f}")
    epochs_bar.close()
    bundle = run.bundle
    return TrainResult(
        out_dir=run.out_dir,
        best_checkpoint=run.out_dir / "best.pt",
        last_checkpoint=run.out_dir / "last.pt",
        best_epoch=run.best[1],
        best_val_loss_mm=run.best[0],
        history=run.history,
        seconds=time.perf_counter() - start,
        config=run.config,
        num_train_windows=len(bundle.train),
        num_val_windows=len(bundle.val),
        model=run.model.eval(),
        optimizer_steps=run.total_steps,
        windows_seen=dict(run.seen),
    )


def _start_run(
    config: TrainConfig,
    data: str | Path | Sequence[Episode],
    out: str | Path | None,
    init: str | Path | None,
    read_options: Mapping[str, Any] | None,
    runs_root: str | Path,
    ctx: DistContext,
) -> _Run:
    """Model, data, run directory, DDP wrapper, sampler and optimizer; writes ``config.json`` (rank 0)."""
    _seed_everything(config.seed)
    model, init_path = build_model(config, init)
    if init_path:
        config = config.with_model(unwrap_model(model).config)
    window_config = config.window_config()
    bundle = prepare_data(config, data, read_options)
    out_dir = Path(
        broadcast_object(str(run_dir(out, config.recipe, runs_root)) if ctx.is_main else None, ctx)
    )
    model.to(ctx.device).train()
    # Same initial weights on every rank (DDP also broadcasts them), different dropout masks per rank.
    torch.manual_seed(config.seed * 1000 + ctx.rank + 1)
    net = wrap_for_ddp(model, ctx)
    tensors = _device_tensors(bundle, config.wrist_weight, ctx.device, model_needs_waist(model))
    iterations = config.iterations_per_epoch(len(bundle.train))
    if config.batch_size < ctx.world_size:
        raise ValueError(f"batch_size: expected >= world size {ctx.world_size}, found {config.batch_size}")
    sampler = make_sampler(config, bundle.train_transition, iterations[0], ctx.rank, ctx.world_size)
    optimizer, scheduler = make_optimizer(net, config)
    extra = _run_extra(config, bundle, sampler, iterations, ctx)
    metadata = checkpoint_metadata(config, model, window_config, bundle, init_path, extra)
    if ctx.is_main:
        write_config(out_dir / "config.json", config, bundle, window_config, init_path, ctx)
        logger.info(
            "%s: %d train windows (%d transition), %d val windows, %d iterations (%s) in %d epochs -> %s",
            config.recipe,
            len(bundle.train),
            int(bundle.train_transition.sum()),
            len(bundle.val),
            sum(iterations),
            config.schedule,
            config.epochs,
            out_dir,
        )
    run = _Run(
        config, ctx, model, net, bundle, tensors, sampler, iterations, optimizer, scheduler, out_dir, metadata
    )
    # The augmentation's random stream: seeded per run and rank, apart from dropout and batch order.
    run.generator = torch.Generator(device=ctx.device).manual_seed(config.seed * 1000 + ctx.rank + 7)
    return run


def build_model(config: TrainConfig, init: str | Path | None) -> tuple[nn.Module, str]:
    """The network a run starts from, and the base checkpoint's path (``""`` for none).

    Without ``init``: a freshly initialised model of ``config.architecture`` (looked up by name in
    the checkpoint registry) with ``config.model``. With ``init``: the checkpoint's model, whatever
    architecture it has, after checking that it fits the run's windows.
    """
    if init is None:
        return get_architecture(config.architecture).build(config.model), ""
    expected = expected_for_windows(config.window_config(), include_heading=True)
    model, meta = load_checkpoint(init, expected=expected)
    if meta.architecture != config.architecture:
        logger.info(
            "%s: fine-tuning its architecture %r (the config named %r)",
            init,
            meta.architecture,
            config.architecture,
        )
    return model, str(init)


def make_optimizer(
    net: nn.Module, config: TrainConfig
) -> tuple[torch.optim.Optimizer, torch.optim.lr_scheduler.MultiStepLR]:
    """Adam (``lr``, ``weight_decay``) and its MultiStepLR schedule (``milestones``, ``gamma``)."""
    optimizer = torch.optim.Adam(net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    scheduler = torch.optim.lr_scheduler.MultiStepLR(
        optimizer, milestones=list(config.milestones), gamma=config.gamma
    )
    return optimizer, scheduler


def model_needs_waist(model: nn.Module) -> bool:
    """Whether ``model`` (or the module a DDP wrapper holds) takes the waist's history."""
    return bool(getattr(unwrap_model(model), "needs_waist", False))


def _device_tensors(
    bundle: TrainingData, wrist_weight: float, device: torch.device, waist: bool = False
) -> _Tensors:
    """The run's windows as tensors on ``device``; with ``waist``, their waist histories too.

    Raises:
        ValueError: ``waist`` is asked for and a split's windows were built without it.
    """

    def stack(a: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32)).to(device)

    def waist_of(windows: Any, split: str) -> torch.Tensor | None:
        if not waist:
            return None
        if windows.waist is None:
            raise ValueError(f"the model takes the waist's history, but the {split} windows carry none")
        return stack(windows.waist)

    return _Tensors(
        train_waist=waist_of(bundle.train, "train"),
        val_waist=waist_of(bundle.val, "val"),
        train_hist=stack(bundle.train.history),
        train_fut=stack(bundle.train.future),
        val_hist=stack(bundle.val.history),
        val_fut=stack(bundle.val.future),
        val_transition=torch.from_numpy(bundle.val_transition).to(device),
        weights=joint_weights(wrist_weight).to(device),
    )


def _run_extra(
    config: TrainConfig, bundle: TrainingData, sampler: Sampler, iterations: list[int], ctx: DistContext
) -> dict[str, Any]:
    """The run's counts and settings kept in each checkpoint's ``extra``."""
    return {
        "world_size": ctx.world_size,
        "num_train_windows": len(bundle.train),
        "num_val_windows": len(bundle.val),
        "num_train_transition": int(bundle.train_transition.sum()),
        "transitions": config.transitions,
        "schedule": config.schedule,
        "transition_batch_size": getattr(sampler, "transition_batch_size", None),
        "iterations": sum(iterations),
        "optimizer_steps": sum(iterations) * (2 if config.schedule == "alternate" else 1),
    }


def _train_epoch(run: _Run, epoch: int, show: bool) -> tuple[float, float]:
    """One epoch's optimizer steps; returns the loss sum (mm x windows) and windows, summed over ranks."""
    sampler, tensors, device = run.sampler, run.tensors, run.ctx.device
    sampler.set_epoch(epoch)
    set_iterations(sampler, run.iterations[epoch])
    total, count = torch.zeros((), dtype=torch.float64, device=device), 0
    batches = index_batches(sampler, device)
    bar = tqdm(
        batches, total=len(sampler), desc=f"epoch {epoch + 1}", unit="step", leave=False, disable=not show
    )
    for step, idx in enumerate(bar):
        waist = None if tensors.train_waist is None else tensors.train_waist[idx]
        history, future, waist = augment_windows(
            tensors.train_hist[idx], tensors.train_fut[idx], waist, run.config.augment, run.generator
        )
        step_args = (run.net, run.optimizer, history, future, tensors.weights, run.config.clip_grad_norm)
        # The waist only for a network that takes it, the loss options only when set: other runs call
        # the step exactly as before.
        options: dict[str, Any] = {} if waist is None else {"waist": waist}
        if run.config.velocity_weight or run.config.step_ramp:
            options.update(velocity_weight=run.config.velocity_weight, step_ramp=run.config.step_ramp)
        loss = train_step(*step_args, **options)
        total += loss.to(torch.float64) * idx.numel()
        count += idx.numel()
        run.seen[stream_of(sampler, step)] += idx.numel() * run.ctx.world_size
        run.total_steps += 1
    run.scheduler.step()
    sync_buffers(run.model, run.ctx)
    train_sum, train_n = all_sum([float(total), float(count)], run.ctx)
    return train_sum, train_n


def _finish_epoch(
    run: _Run, epoch: int, lr: float, train_sum: float, train_n: float, seconds: float
) -> tuple[dict[str, float], dict[str, float]]:
    """Validate the epoch's model; returns its ``log.csv`` row and the validation errors."""
    tensors, config = run.tensors, run.config
    val = validate(
        run.model,
        tensors.val_hist,
        tensors.val_fut,
        tensors.val_transition,
        tensors.weights,
        config.eval_batch_size,
        run.ctx,
        tensors.val_waist,
    )
    val_loss = objective(val, config.transition_fraction)
    if not math.isfinite(val_loss) or not math.isfinite(train_sum):
        raise ValueError(
            f"{run.out_dir}: epoch {epoch}: loss is not finite "
            f"(train {train_sum / max(train_n, 1)}, val {val_loss}); lower the learning rate"
        )
    row = {
        "epoch": epoch,
        "lr": lr,
        "train_loss_mm": train_sum / max(train_n, 1),
        "val_loss_mm": val_loss,
        "val_mpjpe_mm": val["mpjpe"],
        "val_wrist_mm": val["wrist"],
        "val_transition_mpjpe_mm": val["mpjpe_transition"],
        "val_transition_wrist_mm": val["wrist_transition"],
        "seconds": seconds,
        "steps": run.total_steps,
    }
    return row, val


def _record_epoch(run: _Run, epoch: int, row: dict[str, float], val: Mapping[str, float]) -> None:
    """Keep the row; on rank 0 append it to ``log.csv`` and save ``last.pt`` (and ``best.pt``)."""
    run.history.append(row)
    val_loss = row["val_loss_mm"]
    improved = val_loss < run.best[0]
    if improved:
        run.best = (val_loss, epoch)
    if not run.ctx.is_main:
        return
    append_log(run.out_dir / "log.csv", row)
    metadata = run.metadata
    extra = {**metadata["extra"], "windows_seen": dict(run.seen), "steps_done": run.total_steps}
    meta = {**metadata, "extra": extra, "epoch": epoch, "val_loss_mm": val_loss}
    if improved:
        save_checkpoint(run.out_dir / "best.pt", run.model, meta)
    save_checkpoint(run.out_dir / "last.pt", run.model, meta)
    logger.info(
        "%s epoch %d/%d: train %.1f mm, val %.1f mm (mpjpe %.1f, transition %.1f)%s",
        run.config.recipe,
        epoch + 1,
        run.config.epochs,
        row["train_loss_mm"],
        val_loss,
        val["mpjpe"],
        val["mpjpe_transition"],
        " *" if improved else "",
    )


def _seed_everything(seed: int) -> None:
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
