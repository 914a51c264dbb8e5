"""STS-GCN as ManiCast uses it: space-time separable graph convolutions, then a temporal CNN.

Sofianos et al. (ICCV 2021) factor the space-time graph of a pose sequence into a learnable
temporal adjacency per joint ``(J, T, T)`` and a learnable spatial adjacency per frame ``(T, J, J)``.
ManiCast stacks four such layers with coordinate channels 3 -> 64 -> 32 -> 64 -> 3 (each: graph
convolution, 1x1 convolution, BatchNorm, dropout, a residual branch and PReLU), then extrapolates
in time with four 3x3 convolutions that treat the frames as channels (10 -> 25 -> 25 -> 25 -> 25,
PReLU, residuals after the first). About 34k parameters for 7 joints.

The modules and parameter names are the original code's, whose tensors are ``(B, C, T, J)``
(coordinates as channels). The ST-GCN layers run them in a node-major ``(T*J, B, C)`` layout and
compute the same function with fewer operations: the graph convolution as the paper's two products
(temporal, then spatial) on strided views instead of one ``(T*J)^2`` product, applied on the narrower
side of each 1x1 convolution (the two commute), and PReLU with a faster backward (the temporal CNN's
too). Dropout draws its masks as 16-bit integers, four per 64-bit random word (``nn.Dropout``'s
distribution with ``p`` rounded to 1/65536, not its masks), and the forecast comes out contiguous
(the loss's norm over the last axis of a permuted view cost more than the model's last layers).
``benchmarks/bench_stsgcn.py`` times the training step against the implementation before (kept as
the reference of ``tests/forecast/test_forecast_stsgcn.py``: same outputs and gradients to rounding).
The public interface is the project's ``(B, T, J, 3)`` in metres.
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

        The paper's two products, each one batched matrix product on strided views (no copies): the
        temporal adjacency per joint, ``(J, T, T)`` times ``(J, T, R)``, then the spatial one per
        frame, ``(T, J, J)`` times ``(T, J, R)``. That is ``T*J*(T+J)*R`` multiply-adds instead of
        the ``(T*J)^2 * R`` of one product with :meth:`operator` (4.1x fewer for 10 frames of 7
        joints); the map is the same.
        """
        frames, joints = self.spatial.shape[0], self.spatial.shape[1]
        nodes = x.view(frames, joints, -1)  # (T, J, R)
        mixed = torch.bmm(self.temporal.transpose(1, 2), nodes.transpose(0, 1))  # (J, T_out, R)
        out = torch.bmm(self.spatial.transpose(1, 2), mixed.transpose(0, 1))  # (T, J_out, R)
        return out.view(frames * joints, -1)


class STGCNLayer(nn.Module):
    """Graph convolution, 1x1 channel convolution, BatchNorm, dropout, residual, PReLU.

    The modules (and so the state dict) are the original ``(B, C, T, J)`` network's. The forward runs
    in a node-major layout, ``(T*J, B, C)``, without copies: the graph convolution is two batched
    products on ``(T, J, B*C)`` views, the 1x1 convolutions are linear maps of ``(T*J*B, C)`` rows,
    and BatchNorm reduces those rows per channel. Dropout keeps each element with probability
    ``1 - p`` (:func:`_keep_mask`). Input ``(T*J, B, C_in)``, output ``(T*J, B, C_out)``.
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
        """``(T*J, B, C_in)`` -> ``(T*J, B, C_out)``.

        The graph convolution and the 1x1 convolution act on different axes, so they commute: the
        layer applies the graph on the narrower side (after the convolution when it narrows the
        channels, 64 -> 32 and 64 -> 3, before it otherwise), with the convolution's bias added after
        both, as in the original order.
        """
        nodes, batch, c_in = x.shape
        conv = _child(self.mix, 0, nn.Conv2d)
        norm = _child(self.mix, 1, nn.BatchNorm2d)
        drop = _child(self.mix, 2, nn.Dropout)
        weight = conv.weight.flatten(1)  # (C_out, C_in)
        rows = x.reshape(nodes * batch, c_in)
        if weight.shape[0] < c_in:
            h = self.graph((rows @ weight.t()).view(nodes, -1)).view(nodes * batch, -1) + conv.bias
        else:
            h = F.linear(self.graph(x.reshape(nodes, -1)).view(nodes * batch, c_in), weight, conv.bias)
        h = _batch_norm(norm, h)
        if drop.p > 0 and self.training:
            h = h * _keep_mask(drop.p, h)
        if isinstance(self.residual, nn.Identity):
            res = rows
        else:
            res_conv = _child(self.residual, 0, nn.Conv2d)
            res_norm = _child(self.residual, 1, nn.BatchNorm2d)
            res = _batch_norm(res_norm, F.linear(rows, res_conv.weight.flatten(1), res_conv.bias))
        return _prelu(h + res, self.act.weight).view(nodes, batch, -1)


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


class _SharedSlopePReLU(torch.autograd.Function):
    """PReLU with one shared slope: ``F.prelu``'s forward, a faster backward on a CPU.

    ATen's PReLU backward reduces the slope's gradient inside its elementwise kernel, several times
    slower on a CPU than the forward; here the input's gradient is ``leaky_relu``'s backward (one
    vectorised pass) and the slope's is a dot product with ``min(x, 0)``. The same gradients.
    """

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor, slope: torch.Tensor) -> torch.Tensor:
        ctx.save_for_backward(x, slope)
        return F.prelu(x, slope)

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x, slope = ctx.saved_tensors
        grad = grad.contiguous()
        grad_x = torch.ops.aten.leaky_relu_backward(grad, x, float(slope), False)
        grad_slope = torch.dot(grad.view(-1), x.clamp(max=0.0).view(-1)).view(1)
        return grad_x, grad_slope


def _prelu(x: torch.Tensor, slope: torch.Tensor) -> torch.Tensor:
    """``F.prelu(x, slope)``; with the faster backward of :class:`_SharedSlopePReLU` where it applies.

    That is a contiguous CPU input that needs a gradient and a one-element slope; anything else
    (inference, ONNX export, tracing, an accelerator) runs ``F.prelu`` itself.
    """
    tracked = torch.is_grad_enabled() and (x.requires_grad or slope.requires_grad)
    if tracked and x.device.type == "cpu" and slope.numel() == 1 and x.is_contiguous():
        if not torch.jit.is_tracing() and not torch.compiler.is_compiling():
            out: torch.Tensor = _SharedSlopePReLU.apply(x, slope)
            return out
    return F.prelu(x, slope)


#: Dropout's keep decisions are drawn as 16-bit integers (four from each 64-bit random word).
KEEP_LEVELS = 1 << 16


def keep_probability(p: float) -> float:
    """The keep probability :func:`_keep_mask` realises for dropout ``p``: ``1 - p`` in 1/65536 steps.

    ``round((1 - p) * 65536) / 65536`` (at least one step), within ``7.7e-6`` of ``1 - p`` (0.1 ->
    0.89999390).
    """
    return max(1, round((1.0 - p) * KEEP_LEVELS)) / KEEP_LEVELS


def _keep_mask(p: float, like: torch.Tensor) -> torch.Tensor:
    """Dropout's scaled keep-mask for ``like``: each element kept with :func:`keep_probability`.

    ``1 / q`` where kept, 0 where dropped (``q`` the keep probability, so the mask's mean is 1, as
    ``nn.Dropout``'s), independently per element. The decisions are 16-bit uniform integers, four
    from each 64-bit word of the seeded generator, compared with a threshold: about three times
    cheaper on a CPU than one float32 uniform number per element (``nn.Dropout``'s ``bernoulli_`` is
    slower still). The masks are ``nn.Dropout``'s in distribution with ``p`` rounded to 1/65536, not
    element for element.
    """
    keep = keep_probability(p)
    count = like.numel()
    words = torch.empty((count + 3) // 4, dtype=torch.int64, device=like.device)
    words.random_(-(1 << 63), None)  # every bit uniform (the default range leaves the top bit 0)
    draws = words.view(torch.int16)[:count].view(like.shape)  # uniform in [-32768, 32767]
    threshold = round(keep * KEEP_LEVELS) - KEEP_LEVELS // 2
    return draws.lt(threshold).to(like.dtype).mul_(1.0 / keep)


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
        """``(B, T_in, C, J)`` -> ``(B, T_out, C, J)`` (PReLU with :func:`_prelu`'s faster backward)."""
        return _prelu(self.block(x), self.act.weight)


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
        # (B, T_fut, C, J) -> (B, T_fut, J, C), contiguous: a loss over the last axis of the permuted
        # view (an L2 norm over 3 strided numbers) costs ~4x more, forward and backward, than the copy.
        future = x.permute(0, 1, 3, 2).contiguous()
        if c.predict_offsets:
            future = future + history[:, -1:]
        return future


def count_parameters(model: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
