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
from manicast.forecast.protocol import check_history, check_waist

logger = logging.getLogger(__name__)

#: Fast-path backends, in order of preference.
BACKENDS = ("onnxruntime", "torchscript")


def _frozen_copy(model: nn.Module) -> nn.Module:
    """A CPU copy in eval mode with gradients off (the caller's module is left as it is)."""
    out = copy.deepcopy(model).to("cpu").eval()
    for p in out.parameters():
        p.requires_grad_(False)
    return out


def _model_needs_waist(model: nn.Module) -> bool:
    """Whether the network's forward takes the waist's history (``MLPConfig.waist_input``)."""
    return bool(getattr(model, "needs_waist", False))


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

    @property
    def needs_waist(self) -> bool:
        """Whether :meth:`forecast` needs ``waist`` (a network trained with the waist's history)."""
        return _model_needs_waist(self.model)

    def forecast(self, history: np.ndarray, waist: np.ndarray | None = None) -> np.ndarray:
        """``(B, T_hist, J, 3)`` metres -> ``(B, T_fut, J, 3)`` metres (float32).

        ``waist``: ``(B, T_hist, 3)`` metres, the waist's history in the same frame; needed when
        :attr:`needs_waist`, ignored otherwise.
        """
        c = network_shape(self.model)
        history = check_history(history, c.history, c.joints)
        track = check_waist(waist, history) if self.needs_waist else None
        out = np.empty((history.shape[0], c.horizon, c.joints, 3), np.float32)
        with torch.inference_mode():
            for start in range(0, history.shape[0], self.batch_size):
                chunk = torch.from_numpy(history[start : start + self.batch_size])
                if track is None:
                    pred = self.model(chunk)
                else:
                    pred = self.model(chunk, torch.from_numpy(track[start : start + self.batch_size]))
                out[start : start + chunk.shape[0]] = pred.numpy()
        return out


def _example_inputs(model: nn.Module) -> tuple[torch.Tensor, ...]:
    """Zero inputs of one window: the history, and the waist's history when the network takes it."""
    c = network_shape(model)
    example = torch.zeros(1, c.history, c.joints, 3)
    if _model_needs_waist(model):
        return example, torch.zeros(1, c.history, 3)
    return (example,)


def export_onnx(model: nn.Module) -> bytes:
    """The network as an ONNX model (opset 17) with a dynamic batch axis, in memory.

    Inputs ``history`` ``(B, T_hist, J, 3)`` and, for a network that takes it, ``waist``
    ``(B, T_hist, 3)``; output ``future``.
    """
    model = _frozen_copy(model)
    inputs = _example_inputs(model)
    names = ["history", "waist"][: len(inputs)]
    buffer = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript-based exporter announces its deprecation
        torch.onnx.export(
            model,
            inputs,
            buffer,  # type: ignore[arg-type]  # torch's stub omits the file objects export accepts
            dynamo=False,
            input_names=names,
            output_names=["future"],
            dynamic_axes={**{n: {0: "batch"} for n in names}, "future": {0: "batch"}},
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
        self.needs_waist = _model_needs_waist(model)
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
            with torch.inference_mode(False), torch.no_grad(), warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self._module = torch.jit.freeze(torch.jit.trace(eager, _example_inputs(eager)))
            self._run = self._run_torchscript
        self.max_abs_diff_m = self._verify(eager, atol)
        logger.debug("fast %s forecaster ready (max |fast - eager| = %.2e m)", backend, self.max_abs_diff_m)

    def _run_onnx(self, history: np.ndarray, waist: np.ndarray | None = None) -> np.ndarray:
        feeds = {"history": history} if waist is None else {"history": history, "waist": waist}
        return self._session.run(None, feeds)[0]

    def _run_torchscript(self, history: np.ndarray, waist: np.ndarray | None = None) -> np.ndarray:
        with torch.no_grad():
            if waist is None:
                return self._module(torch.from_numpy(history)).numpy()
            return self._module(torch.from_numpy(history), torch.from_numpy(waist)).numpy()

    def _verify(self, eager: nn.Module, atol: float) -> float:
        """Max ``|fast - eager|`` in metres on pose-like probes; raises if above the allowed difference.

        The allowed difference is ``atol`` plus twice the eager network's own float32 rounding (its
        distance to the same network in float64). Most networks round far below ``atol``; one that
        does not (the release's ``scratch``: 1.4e-5 m from its float64 self on the probes) cannot be
        matched more closely than it matches itself.
        """
        c = self.config
        probe = _pose_like_probe(c.history, c.joints)
        # The waist probe: a body drifting at up to ~0.5 m/s, at the origin at the last frame.
        steps = np.arange(c.history, dtype=np.float32)[None, :, None] - (c.history - 1)
        drift = np.random.default_rng(1).uniform(-0.5, 0.5, (probe.shape[0], 1, 3)) / 25.0
        waist = (drift * steps).astype(np.float32) if self.needs_waist else None
        inputs = [torch.from_numpy(probe)] + ([] if waist is None else [torch.from_numpy(waist)])
        with torch.inference_mode():
            expected = eager(*inputs).numpy()
            exact = copy.deepcopy(eager).double()(*(x.double() for x in inputs)).numpy()
        if waist is None:
            got = np.concatenate([self._run(probe[:1]), self._run(probe[1:])])
        else:
            got = np.concatenate([self._run(probe[:1], waist[:1]), self._run(probe[1:], waist[1:])])
        diff = float(np.abs(got - expected).max())
        rounding = float(np.abs(expected - exact).max())
        allowed = atol + 2.0 * rounding
        if not diff < allowed:
            raise ValueError(
                f"fast {self.backend} forecaster differs from eager by {diff:.3g} m (allowed "
                f"{allowed:.3g} m: atol {atol} + twice the eager network's float32 rounding {rounding:.3g} m)"
            )
        return diff

    def forecast(self, history: np.ndarray, waist: np.ndarray | None = None) -> np.ndarray:
        """``(B, T_hist, J, 3)`` metres -> ``(B, T_fut, J, 3)`` metres (float32).

        ``waist``: ``(B, T_hist, 3)`` metres, the waist's history in the same frame; needed when
        :attr:`needs_waist`, ignored otherwise.
        """
        c = self.config
        history = check_history(history, c.history, c.joints)
        track = check_waist(waist, history) if self.needs_waist else None
        if history.shape[0] == 0:  # ONNX Runtime refuses a batch of 0; eager returns an empty array
            return np.empty((0, c.horizon, c.joints, 3), np.float32)
        if track is None:
            return self._run(np.ascontiguousarray(history))
        return self._run(np.ascontiguousarray(history), np.ascontiguousarray(track))
