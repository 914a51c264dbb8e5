"""``bench forecast``: latency of the inference path against eager PyTorch, and training throughput.

Both paths run the same network on one thread at batch 1, NumPy in and out, in the same process and
interleaved call by call, so load from other processes hits both alike; the ratio is what to read.
"""

from __future__ import annotations

import copy
import logging
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch

from manicast.forecast.inference import BACKENDS, FastForecaster
from manicast.forecast.stsgcn import STSGCN, count_parameters
from manicast.forecast.train import measure_train_throughput

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class BenchConfig:
    """What ``bench forecast`` measures.

    Attributes:
        iterations: timed forecasts per path.
        warmup: untimed forecasts per path first.
        backend: the fast path's backend (see :data:`manicast.forecast.inference.BACKENDS`).
        train_batch: windows per training step for the throughput.
        train_steps: timed training steps (after 2 untimed ones).
        threads: torch and ONNX Runtime threads (1: the closed loop's budget).
        seed: seed of the weights and inputs.
    """

    iterations: int = 2000
    warmup: int = 200
    backend: str = "onnxruntime"
    train_batch: int = 256
    train_steps: int = 20
    threads: int = 1
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("iterations", "train_batch", "train_steps", "threads"):
            if getattr(self, name) < 1:
                raise ValueError(f"BenchConfig.{name} must be >= 1 (got {getattr(self, name)!r})")
        if self.warmup < 0:
            raise ValueError(f"BenchConfig.warmup must be >= 0 (got {self.warmup!r})")
        if self.backend not in BACKENDS:
            raise ValueError(f"BenchConfig.backend must be one of {BACKENDS} (got {self.backend!r})")


def _stats(seconds: list[float]) -> dict[str, float]:
    ms = np.asarray(seconds) * 1000.0
    return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99))}


def bench_forecast(config: BenchConfig | None = None, model: STSGCN | None = None) -> dict[str, Any]:
    """Measure the fast inference path against eager PyTorch, and training throughput.

    Args:
        config: what to measure.
        model: the network (default: a freshly initialised :class:`STSGCN`; the cost does not depend
            on the weights).

    Returns:
        ``{"eager_ms": {"median", "p99"}, "fast_ms": {...}, "speedup", "max_abs_diff_m",
        "train_windows_per_s", "backend", "parameters", "config"}``.
    """
    config = config or BenchConfig()
    threads_before = torch.get_num_threads()
    torch.set_num_threads(config.threads)
    try:
        torch.manual_seed(config.seed)
        model = (model or STSGCN()).eval()
        c = model.config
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
        # The trainer's own step (pre-stacked windows, weighted loss, Adam) on a copy of the model.
        throughput = measure_train_throughput(
            copy.deepcopy(model), batch_size=config.train_batch, steps=config.train_steps, seed=config.seed
        )
    finally:
        torch.set_num_threads(threads_before)
    eager_ms, fast_ms = _stats(eager_s), _stats(fast_s)
    return {
        "eager_ms": eager_ms,
        "fast_ms": fast_ms,
        "speedup": eager_ms["median"] / fast_ms["median"],
        "max_abs_diff_m": diff,
        "train_windows_per_s": throughput,
        "backend": config.backend,
        "parameters": count_parameters(model),
        "config": asdict(config),
    }
