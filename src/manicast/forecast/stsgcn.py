"""STS-GCN as ManiCast uses it: space-time separable graph convolutions, then a temporal CNN.

Sofianos et al. (ICCV 2021) factor the space-time graph of a pose sequence into a learnable
temporal adjacency per joint ``(J, T, T)`` and a learnable spatial adjacency per frame ``(T, J, J)``.
ManiCast stacks four such layers with coordinate channels 3 -> 64 -> 32 -> 64 -> 3 (each: graph
convolution, 1x1 convolution, BatchNorm, dropout, a residual branch and PReLU), then extrapolates
in time with four 3x3 convolutions that treat the frames as channels (10 -> 25 -> 25 -> 25 -> 25,
PReLU, residuals after the first). About 34k parameters for 7 joints.

The modules and parameter names are the original code's, whose tensors are ``(B, C, T, J)``
(coordinates as channels). The ST-GCN layers run them in a node-major ``(T*J, B, C)`` layout, where the
graph convolution, the 1x1 convolutions and BatchNorm are each one matrix product or one contiguous
reduction (about 1.3x faster training on a CPU; same outputs, gradients and dropout masks, see
``benchmarks/bench_stsgcn.py``). The public interface is the project's ``(B, T, J, 3)`` in metres.
``predict_offsets=True`` (off by default, not in the paper) adds the last observed pose to the output
and starts the network at CUR (see :class:`STSGCNConfig`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, TypeVar

import torch
import torch.nn.functional as F
from torch import nn


@dataclass(frozen=True)
class STSGCNConfig:
    """Architecture of the forecaster (defaults: ManiCast's release).

    Attributes:
        joints: joints ``J`` per pose (7 upper-body joints).
        history: observed frames ``T_hist`` (10 = 0.4 s at 25 Hz).
        horizon: forecast frames ``T_fut`` (25 = 1 s at 25 Hz).
        channels: coordinate channels through the ST-GCN layers; starts and ends at 3 (x, y, z).
        tcn_layers: temporal CNN layers (the first maps ``history`` to ``horizon`` frames).
        tcn_kernel: odd square kernel size of the temporal CNN.
        dropout: dropout of the ST-GCN layers (the release's ``st_gcnn_dropout``).
        tcn_dropout: dropout of the temporal CNN layers (the release's ``tcnn_dropout``).
        predict_offsets: not in the paper (default off): the network's output is added to the last
            observed pose, so it learns displacements, and the temporal CNN's BatchNorm scales start at
            zero so that a fresh network forecasts exactly CUR (the "zero-init residual" trick; the
            paper's network starts ~1 m off, as BatchNorm gives its output unit variance). Same
            parameters and names; it trains to a useful forecaster in far fewer steps.
    """

    joints: int = 7
    history: int = 10
    horizon: int = 25
    channels: tuple[int, ...] = (3, 64, 32, 64, 3)
    tcn_layers: int = 4
    tcn_kernel: int = 3
    dropout: float = 0.1
    tcn_dropout: float = 0.0
    predict_offsets: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "channels", tuple(int(c) for c in self.channels))
        for name in ("joints", "history", "horizon", "tcn_layers", "tcn_kernel"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"STSGCNConfig.{name} must be a positive int (got {value!r})")
        if len(self.channels) < 2 or self.channels[0] != 3 or self.channels[-1] != 3:
            raise ValueError(f"STSGCNConfig.channels must start and end with 3 (got {self.channels!r})")
        if any(c < 1 for c in self.channels):
            raise ValueError(f"STSGCNConfig.channels must be positive (got {self.channels!r})")
        if self.tcn_kernel % 2 != 1:
            raise ValueError(f"STSGCNConfig.tcn_kernel must be odd (got {self.tcn_kernel!r})")
        if not isinstance(self.predict_offsets, bool):
            raise ValueError(f"STSGCNConfig.predict_offsets must be a bool (got {self.predict_offsets!r})")
        for name in ("dropout", "tcn_dropout"):
            value = getattr(self, name)
            if not 0.0 <= value < 1.0:
                raise ValueError(f"STSGCNConfig.{name} must be in [0, 1) (got {value!r})")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (``channels`` as a list), for checkpoints."""
        out = asdict(self)
        out["channels"] = list(self.channels)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> STSGCNConfig:
        """Inverse of :meth:`to_dict`; unknown keys raise a ``ValueError`` naming them."""
        unknown = sorted(set(data) - set(cls.__dataclass_fields__))
        if unknown:
            raise ValueError(f"STSGCNConfig: unknown field(s) {unknown} in {data!r}")
        return cls(**data)


class SpaceTimeGraphConv(nn.Module):
    """Separable graph convolution: mix frames per joint, then joints per frame.

    Input and output ``(T*J, R)``: the ``T*J`` space-time nodes (frame-major) as rows.
    """

    def __init__(self, frames: int, joints: int) -> None:
        super().__init__()
        self.temporal = nn.Parameter(torch.empty(joints, frames, frames))  # (J, T_in, T_out)
        self.spatial = nn.Parameter(torch.empty(frames, joints, joints))  # (T, J_in, J_out)
        nn.init.uniform_(self.temporal, -1.0 / math.sqrt(frames), 1.0 / math.sqrt(frames))
        nn.init.uniform_(self.spatial, -1.0 / math.sqrt(joints), 1.0 / math.sqrt(joints))

    def operator(self) -> torch.Tensor:
        """Both adjacencies as one ``(T*J, T*J)`` matrix.

        ``M[(t, j), (s, k)] = temporal[j, t, s] * spatial[s, j, k]``.
        """
        frames, joints = self.spatial.shape[0], self.spatial.shape[1]
        combined = torch.einsum("jts,sjk->tjsk", self.temporal, self.spatial)
        return combined.reshape(frames * joints, frames * joints)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(T*J, R)`` -> ``(T*J, R)``: rows are the frame-major ``(t, j)`` nodes, columns anything.

        Applying the temporal then the spatial adjacency (the original two einsums) equals one product
        with :meth:`operator`. With the nodes as rows, the whole batch (``R = B*C``) is one
        ``(T*J) x (T*J)`` by ``(T*J) x R`` matrix product.
        """
        return self.operator().t() @ x


class STGCNLayer(nn.Module):
    """Graph convolution, 1x1 channel convolution, BatchNorm, dropout, residual, PReLU.

    The modules (and so the state dict) are the original ``(B, C, T, J)`` network's. The forward runs
    in a node-major layout, ``(T*J, B, C)``, in which each step is a single matrix product or a
    contiguous per-channel reduction: the graph convolution multiplies ``(T*J, B*C)`` from the left,
    the 1x1 convolutions are linear maps of ``(T*J*B, C)`` rows, and BatchNorm reduces those rows per
    channel. Dropout draws its mask in the original ``(B, C, T, J)`` order, so a seeded training run
    draws the same masks as the original layout (and leaves the generator in the same state).
    Input ``(T*J, B, C_in)``, output ``(T*J, B, C_out)``.
    """

    def __init__(self, in_channels: int, out_channels: int, frames: int, joints: int, dropout: float) -> None:
        super().__init__()
        self.graph = SpaceTimeGraphConv(frames, joints)
        self.mix = nn.Sequential(
            nn.Conv2d(in_channels, out_channels, kernel_size=1),
            nn.BatchNorm2d(out_channels),
            nn.Dropout(dropout),
        )
        if in_channels == out_channels:
            self.residual: nn.Identity | nn.Sequential = nn.Identity()
        else:
            self.residual = nn.Sequential(
                nn.Conv2d(in_channels, out_channels, kernel_size=1), nn.BatchNorm2d(out_channels)
            )
        self.act = nn.PReLU()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(T*J, B, C_in)`` -> ``(T*J, B, C_out)``."""
        nodes, batch, _ = x.shape
        conv = _child(self.mix, 0, nn.Conv2d)
        norm = _child(self.mix, 1, nn.BatchNorm2d)
        drop = _child(self.mix, 2, nn.Dropout)
        h = self.graph(x.reshape(nodes, -1)).reshape(nodes * batch, -1)
        h = _batch_norm(norm, F.linear(h, conv.weight.flatten(1), conv.bias))
        if drop.p > 0 and self.training:
            h = h * _dropout_noise(drop.p, (batch, h.shape[1], nodes), h).permute(2, 0, 1).reshape(h.shape)
        rows = x.reshape(nodes * batch, -1)
        if isinstance(self.residual, nn.Identity):
            res = rows
        else:
            res_conv = _child(self.residual, 0, nn.Conv2d)
            res_norm = _child(self.residual, 1, nn.BatchNorm2d)
            res = _batch_norm(res_norm, F.linear(rows, res_conv.weight.flatten(1), res_conv.bias))
        return F.prelu(h + res, self.act.weight).reshape(nodes, batch, -1)


def _batch_norm(norm: nn.BatchNorm2d, rows: torch.Tensor) -> torch.Tensor:
    """``norm`` applied to ``(N, C)`` rows (the ``N = B*T*J`` positions of a ``(B, C, T, J)`` map).

    The same statistics, running-average update and ``num_batches_tracked`` count as calling ``norm``
    on the ``(B, C, T, J)`` map.
    """
    momentum = 0.0 if norm.momentum is None else norm.momentum
    if norm.training and norm.track_running_stats and norm.num_batches_tracked is not None:
        norm.num_batches_tracked.add_(1)
        if norm.momentum is None:  # a cumulative average, as nn.BatchNorm2d keeps it
            momentum = 1.0 / float(norm.num_batches_tracked)
    use_batch = norm.training or norm.running_mean is None
    return F.batch_norm(
        rows, norm.running_mean, norm.running_var, norm.weight, norm.bias, use_batch, momentum, norm.eps
    )


def _dropout_noise(p: float, shape: tuple[int, int, int], like: torch.Tensor) -> torch.Tensor:
    """Dropout's scaled keep-mask ``(B, C, T*J)`` drawn as ``nn.Dropout`` draws it on the CPU.

    ``nn.Dropout`` on a CPU tensor fills ``empty_like(input).bernoulli_(1 - p)`` in memory order and
    divides by ``1 - p``; drawing it for the original contiguous ``(B, C, T, J)`` map gives the same
    mask, element for element, whatever layout the forward uses.
    """
    noise = torch.empty(shape, dtype=like.dtype, device=like.device).bernoulli_(1.0 - p)
    return noise.div_(1.0 - p)


_M = TypeVar("_M", bound=nn.Module)


def _child(block: nn.Sequential, index: int, kind: type[_M]) -> _M:
    """Submodule ``index`` of ``block``, typed as (and checked to be) a ``kind``."""
    module = block[index]
    if not isinstance(module, kind):
        raise TypeError(f"expected a {kind.__name__} at index {index}, found {type(module).__name__}")
    return module


class TemporalCNNLayer(nn.Module):
    """A same-size 2-D convolution over ``(C, J)`` with the frames as channels, BatchNorm, dropout, PReLU.

    Input ``(B, T_in, C, J)``, output ``(B, T_out, C, J)``.
    """

    def __init__(self, in_frames: int, out_frames: int, kernel: int, dropout: float) -> None:
        super().__init__()
        self.block = nn.Sequential(
            nn.Conv2d(in_frames, out_frames, kernel_size=kernel, padding=kernel // 2),
            nn.BatchNorm2d(out_frames),
            nn.Dropout(dropout),
        )
        self.act = nn.PReLU()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, T_in, C, J)`` -> ``(B, T_out, C, J)``."""
        return self.act(self.block(x))


def check_history_shape(history: torch.Tensor, frames: int, joints: int, model: str) -> None:
    """Refuse a history that is not ``(B, frames, joints, 3)`` metres, naming the model.

    The check is skipped while tracing (ONNX export, TorchScript): shapes are fixed there.

    Raises:
        ValueError: the shape does not fit.
    """
    if not torch.jit.is_tracing() and tuple(history.shape[1:]) != (frames, joints, 3):
        raise ValueError(
            f"{model} input must be (B, {frames}, {joints}, 3) metres (got {tuple(history.shape)})"
        )


class STSGCN(nn.Module):
    """The ManiCast forecaster: observed history ``(B, T_hist, J, 3)`` -> future ``(B, T_fut, J, 3)``.

    Positions are waist-relative metres (see :func:`manicast.data.windows.to_local`).
    """

    def __init__(self, config: STSGCNConfig | None = None) -> None:
        super().__init__()
        self.config = config or STSGCNConfig()
        c = self.config
        pairs = zip(c.channels[:-1], c.channels[1:], strict=True)
        self.encoder = nn.ModuleList(
            STGCNLayer(cin, cout, c.history, c.joints, c.dropout) for cin, cout in pairs
        )
        frames = [c.history] + [c.horizon] * c.tcn_layers
        decoder = [
            TemporalCNNLayer(frames[i], frames[i + 1], c.tcn_kernel, c.tcn_dropout)
            for i in range(c.tcn_layers)
        ]
        self.decoder = nn.ModuleList(decoder)
        if c.predict_offsets:
            for layer in decoder:  # every temporal CNN block outputs PReLU(0) = 0 at first
                norm = _child(layer.block, 1, nn.BatchNorm2d)
                nn.init.zeros_(norm.weight)
                nn.init.zeros_(norm.bias)

    def forward(self, history: torch.Tensor) -> torch.Tensor:
        """Forecast the future.

        Args:
            history: ``(B, T_hist, J, 3)`` observed positions in metres.

        Returns:
            ``(B, T_fut, J, 3)`` forecast positions in metres.
        """
        c = self.config
        check_history_shape(history, c.history, c.joints, "STSGCN")
        b, t, j, _ = history.shape
        x = history.permute(1, 2, 0, 3).reshape(t * j, b, 3)  # (B, T, J, C) -> (T*J, B, C): nodes first
        for layer in self.encoder:
            x = layer(x)
        x = x.reshape(t, j, b, -1).permute(2, 0, 3, 1)  # (T*J, B, C) -> (B, T, C, J): frames as channels
        x = self.decoder[0](x)
        for layer in self.decoder[1:]:
            x = layer(x) + x
        future = x.permute(0, 1, 3, 2)  # (B, T_fut, C, J) -> (B, T_fut, J, C)
        if c.predict_offsets:
            future = future + history[:, -1:]
        return future


def count_parameters(model: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
