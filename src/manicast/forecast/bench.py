"""``bench forecast``: latency of the inference path against eager PyTorch, and training throughput.

Both inference paths run the same network on one thread at batch 1, NumPy in and out, in the same
process and interleaved call by call, so load from other processes hits both alike; the ratio is what
to read.

Training throughput is measured the same way against the loop style of the paper's release
(``src/finetune.py`` / ``src/pretrain.py`` of portal-cornell/manicast), re-implemented here from its
description, on the same network and optimizer: a ``Dataset`` holding one float64 array per window
with all 25 markers (its ``CoMaD``/``AMASS`` classes), a shuffling ``DataLoader`` (``num_workers=0``,
default collation), per batch ``.float().to(device)`` and the 7 forecast joints picked out, and per step
its loss ``mean ||(gt - pred) * w||`` x 1000 plus the per-joint error and FDE it logs from the
undetached prediction, accumulated as tensors. Ours (:func:`~manicast.forecast.training.train`):
index batches into one pre-stacked float32 tensor of the 7 joints and
:func:`~manicast.forecast.training.steps.train_step`.
The steps alternate between the two loops (each with its own copy of the network), so load from
other processes hits both alike.
"""

from __future__ import annotations

import copy
import logging
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from manicast.forecast.checkpoint import architecture_names, get_architecture, network_shape
from manicast.forecast.inference import BACKENDS, FastForecaster
from manicast.forecast.stsgcn import count_parameters
from manicast.forecast.training.config import PAPER_ARCHITECTURE
from manicast.forecast.training.loss import joint_weights
from manicast.forecast.training.steps import train_step

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class BenchConfig:
    """What ``bench forecast`` measures.

    Attributes:
        iterations: timed forecasts per path.
        warmup: untimed forecasts per path first.
        backend: the fast path's backend (see :data:`manicast.forecast.inference.BACKENDS`).
        train_batch: windows per training step for the throughput.
        train_steps: timed training steps of each loop (after 2 untimed ones).
        train_windows: windows in the training pool of both loops.
        threads: torch and ONNX Runtime threads (1: the closed loop's budget).
        seed: seed of the weights and inputs.
        architecture: registered architecture built when no model is given (the paper's STS-GCN).
    """

    iterations: int = 2000
    warmup: int = 200
    backend: str = "onnxruntime"
    train_batch: int = 256
    train_steps: int = 20
    train_windows: int = 2048
    threads: int = 1
    seed: int = 0
    architecture: str = PAPER_ARCHITECTURE

    def __post_init__(self) -> None:
        for name in ("iterations", "train_batch", "train_steps", "train_windows", "threads"):
            if getattr(self, name) < 1:
                raise ValueError(f"BenchConfig.{name} must be >= 1 (got {getattr(self, name)!r})")
        if self.warmup < 0:
            raise ValueError(f"BenchConfig.warmup must be >= 0 (got {self.warmup!r})")
        if self.backend not in BACKENDS:
            raise ValueError(f"BenchConfig.backend must be one of {BACKENDS} (got {self.backend!r})")
        if self.architecture not in architecture_names():
            raise ValueError(
                f"BenchConfig.architecture must be one of {architecture_names()} (got {self.architecture!r})"
            )


def _stats(seconds: list[float]) -> dict[str, float]:
    ms = np.asarray(seconds) * 1000.0
    return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99))}


def bench_forecast(config: BenchConfig | None = None, model: nn.Module | None = None) -> dict[str, Any]:
    """Measure the fast inference path against eager PyTorch, and training throughput.

    Args:
        config: what to measure.
        model: the network (default: a freshly initialised model of ``config.architecture``; the cost
            does not depend on the weights).

    Returns:
        ``{"eager_ms": {"median", "p99"}, "fast_ms": {...}, "speedup", "max_abs_diff_m",
        "train_windows_per_s", "release_train_windows_per_s", "train_speedup", "backend", "parameters",
        "config"}`` (``train_speedup``: release-style step time / ours).
    """
    config = config or BenchConfig()
    threads_before = torch.get_num_threads()
    torch.set_num_threads(config.threads)
    try:
        torch.manual_seed(config.seed)
        model = (model or get_architecture(config.architecture).build()).eval()
        c = network_shape(model)
        fast = FastForecaster(model, backend=config.backend, threads=config.threads)
        rng = np.random.default_rng(config.seed)
        inputs = rng.normal(0.0, 0.3, size=(64, 1, c.history, c.joints, 3)).astype(np.float32)

        def eager(x: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                return model(torch.from_numpy(x)).numpy()

        diff = max(float(np.abs(fast.forecast(x) - eager(x)).max()) for x in inputs)
        for i in range(config.warmup):
            eager(inputs[i % 64])
            fast.forecast(inputs[i % 64])
        eager_s: list[float] = []
        fast_s: list[float] = []
        clock = time.perf_counter
        for i in range(config.iterations):
            x = inputs[i % 64]
            t0 = clock()
            eager(x)
            t1 = clock()
            fast.forecast(x)
            t2 = clock()
            eager_s.append(t1 - t0)
            fast_s.append(t2 - t1)
        loops = compare_train_loops(
            model,
            batch_size=config.train_batch,
            steps=config.train_steps,
            num_windows=config.train_windows,
            seed=config.seed,
        )
    finally:
        torch.set_num_threads(threads_before)
    eager_ms, fast_ms = _stats(eager_s), _stats(fast_s)
    return {
        "eager_ms": eager_ms,
        "fast_ms": fast_ms,
        "speedup": eager_ms["median"] / fast_ms["median"],
        "max_abs_diff_m": diff,
        "train_windows_per_s": loops["manicast_windows_per_s"],
        "release_train_windows_per_s": loops["release_windows_per_s"],
        "train_speedup": loops["speedup"],
        "backend": config.backend,
        "parameters": count_parameters(model),
        "config": asdict(config),
    }


# --------------------------------------------------------------------------------------------------
# Training loops: the release's style against ours

#: Markers per frame in the release's windows (all of CoMaD's), and where our 7 forecast joints sit.
_RELEASE_MARKERS = 25


class _ReleaseStyleWindows(torch.utils.data.Dataset):
    """The release's dataset style: a Python list of ``(T_hist + T_fut, 25, 3)`` float64 arrays."""

    def __init__(self, windows: list[np.ndarray]) -> None:
        self.data_lst = windows

    def __len__(self) -> int:
        return len(self.data_lst)

    def __getitem__(self, idx: int) -> np.ndarray:
        return self.data_lst[idx]


def _release_loss(pred: torch.Tensor, target: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """The release's weighted error: ``mean ||(gt - pred) * w||`` over all frames and joints (metres)."""
    diff = (target - pred) * weights.view(1, 1, -1, 1)
    return torch.mean(torch.norm(diff.reshape(-1, 3), 2, 1))


def compare_train_loops(
    model: nn.Module,
    batch_size: int = 256,
    steps: int = 20,
    warmup: int = 2,
    num_windows: int = 2048,
    seed: int = 0,
    device: str | torch.device = "cpu",
) -> dict[str, float]:
    """Training throughput of the release's loop style and of ours, on copies of one network.

    Args:
        model: the network (copied twice; not changed).
        batch_size: windows per step (both loops).
        steps: timed steps per loop (alternating between the loops).
        warmup: untimed steps per loop first.
        num_windows: windows in each loop's pool (random pose-scale positions, metres).
        seed: seed of the windows and of both loops' shuffles.
        device: where the networks run.

    Returns:
        ``{"release_windows_per_s", "manicast_windows_per_s", "release_step_ms", "manicast_step_ms",
        "speedup"}`` (median step times; ``speedup`` = release step time / ours).
    """
    if steps < 1 or batch_size < 1 or num_windows < batch_size:
        raise ValueError(
            f"need steps >= 1 and 1 <= batch_size <= num_windows (got {steps}, {batch_size}, {num_windows})"
        )
    device = torch.device(device)
    c = network_shape(model)
    rng = np.random.default_rng(seed)
    length = c.history + c.horizon
    joints = np.arange(c.joints) * 3 % _RELEASE_MARKERS  # where "our" joints sit among the 25 markers
    markers = rng.normal(0.0, 0.3, size=(num_windows, length, _RELEASE_MARKERS, 3))  # float64, as JSON
    weights = joint_weights(1.0, tuple(map(str, range(c.joints)))).to(device)
    release_step = _release_style_step(model, markers, joints, weights, batch_size, seed, device)
    ours_step = _our_step(model, markers, joints, weights, batch_size, seed, device)
    for _ in range(warmup):
        release_step()
        ours_step()
    times: dict[str, list[float]] = {"release": [], "manicast": []}
    for _ in range(steps):
        times["release"].append(_timed(release_step, device))
        times["manicast"].append(_timed(ours_step, device))
    release_s, ours_s = float(np.median(times["release"])), float(np.median(times["manicast"]))
    return {
        "release_windows_per_s": batch_size / release_s,
        "manicast_windows_per_s": batch_size / ours_s,
        "release_step_ms": release_s * 1000.0,
        "manicast_step_ms": ours_s * 1000.0,
        "speedup": release_s / ours_s,
    }


def _release_style_step(
    model: nn.Module,
    markers: np.ndarray,
    joints: np.ndarray,
    weights: torch.Tensor,
    batch_size: int,
    seed: int,
    device: torch.device,
) -> Callable[[], None]:
    """The release's training step, on a copy of ``model``.

    Per-window arrays, a shuffling DataLoader, per-batch copies and joint selection, and the per-joint
    error and FDE it logs from the undetached prediction. ``markers`` are ``(N, T_hist + T_fut, 25, 3)``
    float64 metres; ``joints`` the forecast joints' columns.
    """
    c = network_shape(model)
    length = c.history + c.horizon
    release_model = copy.deepcopy(model).to(device).train()
    release_opt = torch.optim.Adam(release_model.parameters(), lr=1e-4, weight_decay=1e-5)
    loader = torch.utils.data.DataLoader(
        _ReleaseStyleWindows(list(markers)),
        batch_size=batch_size,
        shuffle=True,
        num_workers=0,
        generator=torch.Generator().manual_seed(seed),
    )

    def release_batches() -> Any:
        while True:
            yield from loader

    release_iter = release_batches()
    running = {"loss": torch.zeros(()), "per_joint": torch.zeros(()), "fde": torch.zeros(())}

    def release_step() -> None:
        batch = next(release_iter).float().to(device)[:, :, joints]
        gt = batch[:, c.history : length]
        release_opt.zero_grad()
        pred = release_model(batch[:, : c.history])
        loss = _release_loss(pred, gt, weights) * 1000
        per_joint = torch.mean(torch.mean(torch.norm(gt - pred, 2, 3), 1), 0) * 1000
        fde = torch.mean(torch.norm((gt[:, -1] - pred[:, -1]).reshape(-1, 3), 2, 1)) * 1000
        loss.backward()
        release_opt.step()
        n = batch.shape[0]
        running["loss"] = running["loss"] + loss * n
        running["per_joint"] = running["per_joint"] + per_joint * n
        running["fde"] = running["fde"] + fde * n

    return release_step


def _our_step(
    model: nn.Module,
    markers: np.ndarray,
    joints: np.ndarray,
    weights: torch.Tensor,
    batch_size: int,
    seed: int,
    device: torch.device,
) -> Callable[[], None]:
    """Our training step, on a copy of ``model``.

    One pre-stacked float32 tensor of the forecast joints, index batches,
    :func:`~manicast.forecast.training.steps.train_step`.
    """
    c = network_shape(model)
    ours_model = copy.deepcopy(model).to(device).train()
    ours_opt = torch.optim.Adam(ours_model.parameters(), lr=1e-4, weight_decay=1e-5)
    stacked = torch.from_numpy(markers[:, :, joints].astype(np.float32)).to(device)
    hist, fut = stacked[:, : c.history], stacked[:, c.history :]
    order = np.random.default_rng(seed + 1)
    num_windows = markers.shape[0]

    def ours_step() -> None:
        idx = torch.from_numpy(order.integers(0, num_windows, batch_size)).to(device)
        train_step(ours_model, ours_opt, hist[idx], fut[idx], weights, None)

    return ours_step


def _timed(fn: Callable[[], None], device: torch.device) -> float:
    """Seconds one call of ``fn`` takes (CUDA synchronised on both sides)."""
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    t0 = time.perf_counter()
    fn()
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    return time.perf_counter() - t0
