"""Trained networks as forecasters: eager PyTorch, and the fast path for 120 Hz closed loops.

Any registered architecture works (the STS-GCN, the quick profile's residual MLP). At batch 1 a
forward of the 34k-parameter STS-GCN is dominated by per-operator overhead, not
arithmetic. The fast path removes it: the network is exported once to ONNX and run by an ONNX
Runtime session on one thread (default), or traced and frozen with TorchScript. Both are checked
against the eager network when built (max abs difference below ``atol`` metres plus the eager
network's own float32 rounding). NumPy in and out;
the session is created once, so a call costs little beyond the network itself.
"""

from __future__ import annotations

import copy
import io
import logging
import warnings

import numpy as np
import torch
from torch import nn

from manicast.forecast.checkpoint import network_shape
from manicast.forecast.protocol import check_history

logger = logging.getLogger(__name__)

#: Fast-path backends, in order of preference.
BACKENDS = ("onnxruntime", "torchscript")


def _frozen_copy(model: nn.Module) -> nn.Module:
    """A CPU copy in eval mode with gradients off (the caller's module is left as it is)."""
    out = copy.deepcopy(model).to("cpu").eval()
    for p in out.parameters():
        p.requires_grad_(False)
    return out


class ModelForecaster:
    """A forecasting network as a :class:`~manicast.forecast.protocol.Forecaster`, in eager PyTorch.

    Any registered architecture (:func:`manicast.forecast.checkpoint.register_architecture`): a module
    mapping ``(B, T_hist, J, 3)`` to ``(B, T_fut, J, 3)`` metres with a ``config`` holding ``history``,
    ``horizon`` and ``joints`` (the STS-GCN, the residual MLP).

    Args:
        model: the trained network (copied; switched to eval mode on CPU).
        name: name in tables and JSON (e.g. the checkpoint's recipe).
        heading: local frame the network was trained in (``"none"`` or ``"canonical"``).
        batch_size: windows per forward when forecasting many at once.
    """

    def __init__(self, model: nn.Module, name: str = "stsgcn", heading: str = "none", batch_size: int = 2048):
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1 (got {batch_size})")
        self.model = _frozen_copy(model)
        self.name = name
        self.heading = heading
        self.batch_size = batch_size

    def forecast(self, history: np.ndarray) -> np.ndarray:
        """``(B, T_hist, J, 3)`` metres -> ``(B, T_fut, J, 3)`` metres (float32)."""
        c = network_shape(self.model)
        history = check_history(history, c.history, c.joints)
        out = np.empty((history.shape[0], c.horizon, c.joints, 3), np.float32)
        with torch.inference_mode():
            for start in range(0, history.shape[0], self.batch_size):
                chunk = torch.from_numpy(history[start : start + self.batch_size])
                out[start : start + chunk.shape[0]] = self.model(chunk).numpy()
        return out


def export_onnx(model: nn.Module) -> bytes:
    """The network as an ONNX model (opset 17) with a dynamic batch axis, in memory."""
    model = _frozen_copy(model)
    c = network_shape(model)
    example = torch.zeros(1, c.history, c.joints, 3)
    buffer = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript-based exporter announces its deprecation
        torch.onnx.export(
            model,
            (example,),
            buffer,  # type: ignore[arg-type]  # torch's stub omits the file objects export accepts
            dynamo=False,
            input_names=["history"],
            output_names=["future"],
            dynamic_axes={"history": {0: "batch"}, "future": {0: "batch"}},
            opset_version=17,
        )
    return buffer.getvalue()


#: A waist-relative upper-body pose (metres, z up, FORECAST_JOINTS order) for the equality check.
_PROBE_POSE = np.array(
    [
        [0.0, -0.10, 0.50],
        [0.0, 0.10, 0.45],
        [0.0, -0.30, 0.45],
        [0.05, 0.15, 0.20],
        [0.05, -0.35, 0.20],
        [0.25, 0.15, 0.15],
        [0.25, -0.35, 0.15],
    ],
    dtype=np.float32,
)


def _pose_like_probe(history: int, joints: int, batch: int = 3) -> np.ndarray:
    """``(batch, history, joints, 3)`` plausible histories: a pose moving at up to ~1 m/s, plus 1 cm noise.

    Random noise of pose scale makes a trained network extrapolate far outside its data, where
    float32 rounding of outputs several metres large would dominate the check.
    """
    rng = np.random.default_rng(0)
    pose = _PROBE_POSE[:joints] if joints <= len(_PROBE_POSE) else rng.normal(0, 0.3, (joints, 3))
    velocity = rng.uniform(-1.0, 1.0, (batch, 1, joints, 3)) / 25.0  # metres per 25 Hz frame
    steps = np.arange(history, dtype=np.float32).reshape(1, history, 1, 1) - (history - 1)
    noise = rng.normal(0.0, 0.01, (batch, history, joints, 3))
    return (pose[None, None] + velocity * steps + noise).astype(np.float32)


class FastForecaster:
    """The project's inference path: an ONNX Runtime session (or a frozen TorchScript trace).

    Args:
        model: the trained network.
        name: name in tables and JSON.
        heading: local frame the network was trained in.
        backend: ``"onnxruntime"`` or ``"torchscript"``.
        threads: intra-op threads of the ONNX Runtime session (TorchScript uses torch's setting).
        atol: largest allowed difference to the eager network, metres, checked when built, on top of
            twice the eager network's own float32 rounding (see :meth:`_verify`).

    Raises:
        ValueError: for an unknown backend, or if the fast outputs differ from eager by more than
            the allowed difference.
    """

    def __init__(
        self,
        model: nn.Module,
        name: str = "stsgcn",
        heading: str = "none",
        backend: str = "onnxruntime",
        threads: int = 1,
        atol: float = 1e-5,
    ) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS} (got {backend!r})")
        if threads < 1:
            raise ValueError(f"threads must be >= 1 (got {threads})")
        self.name = name
        self.heading = heading
        self.backend = backend
        self.config = network_shape(model)
        eager = _frozen_copy(model)
        if backend == "onnxruntime":
            import onnxruntime as ort

            options = ort.SessionOptions()
            options.intra_op_num_threads = threads
            options.inter_op_num_threads = 1
            options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
            options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
            self._session = ort.InferenceSession(
                export_onnx(eager), options, providers=["CPUExecutionProvider"]
            )
            self._run = self._run_onnx
        else:
            example = torch.zeros(1, self.config.history, self.config.joints, 3)
            with torch.inference_mode(False), torch.no_grad(), warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self._module = torch.jit.freeze(torch.jit.trace(eager, (example,)))
            self._run = self._run_torchscript
        self.max_abs_diff_m = self._verify(eager, atol)
        logger.debug("fast %s forecaster ready (max |fast - eager| = %.2e m)", backend, self.max_abs_diff_m)

    def _run_onnx(self, history: np.ndarray) -> np.ndarray:
        return self._session.run(None, {"history": history})[0]

    def _run_torchscript(self, history: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return self._module(torch.from_numpy(history)).numpy()

    def _verify(self, eager: nn.Module, atol: float) -> float:
        """Max ``|fast - eager|`` in metres on pose-like probes; raises if above the allowed difference.

        The allowed difference is ``atol`` plus twice the eager network's own float32 rounding (its
        distance to the same network in float64). Most networks round far below ``atol``; one that
        does not (the release's ``scratch``: 1.4e-5 m from its float64 self on the probes) cannot be
        matched more closely than it matches itself.
        """
        c = self.config
        probe = _pose_like_probe(c.history, c.joints)
        with torch.inference_mode():
            expected = eager(torch.from_numpy(probe)).numpy()
            exact = copy.deepcopy(eager).double()(torch.from_numpy(probe).double()).numpy()
        got = np.concatenate([self._run(probe[:1]), self._run(probe[1:])])
        diff = float(np.abs(got - expected).max())
        rounding = float(np.abs(expected - exact).max())
        allowed = atol + 2.0 * rounding
        if not diff < allowed:
            raise ValueError(
                f"fast {self.backend} forecaster differs from eager by {diff:.3g} m (allowed "
                f"{allowed:.3g} m: atol {atol} + twice the eager network's float32 rounding {rounding:.3g} m)"
            )
        return diff

    def forecast(self, history: np.ndarray) -> np.ndarray:
        """``(B, T_hist, J, 3)`` metres -> ``(B, T_fut, J, 3)`` metres (float32)."""
        c = self.config
        history = check_history(history, c.history, c.joints)
        if history.shape[0] == 0:  # ONNX Runtime refuses a batch of 0; eager returns an empty array
            return np.empty((0, c.horizon, c.joints, 3), np.float32)
        return self._run(np.ascontiguousarray(history))
