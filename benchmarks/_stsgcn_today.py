"""Today's STS-GCN forwards, kept as the references of the fast one (benchmark and tests).

Two earlier implementations of :class:`~manicast.forecast.stsgcn.STSGCN`'s forward, each run with a
model's own modules and parameters (so one set of weights runs through all three):

* :func:`today_forward`: the node-major forward the module had before the fast one (commit f6c4f74):
  the ``(T*J, B, C)`` layout, the graph convolution as one ``(T*J, T*J)`` matrix product applied
  before every 1x1 convolution, dropout masks drawn with ``bernoulli_`` in the original
  ``(B, C, T, J)`` order, the temporal CNN as ``nn`` modules. The baseline of
  ``benchmarks/bench_stsgcn.py``'s ratio ("today's step", issue 21).
* :func:`reference_forward`: the ``(B, C, T, J)`` forward before that, the release's layout, with the
  graph convolution as the release's two einsums (``two_einsum=True``) or one product.

Both take ``(B, T_hist, J, 3)`` metres and return ``(B, T_fut, J, 3)`` metres.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from manicast.forecast.stsgcn import STSGCN, STGCNLayer, TemporalCNNLayer


def _batch_norm(norm: nn.BatchNorm2d, rows: torch.Tensor) -> torch.Tensor:
    """``norm`` on ``(N, C)`` rows with ``nn.BatchNorm2d``'s statistics and running-average update."""
    momentum = 0.0 if norm.momentum is None else norm.momentum
    if norm.training and norm.track_running_stats and norm.num_batches_tracked is not None:
        norm.num_batches_tracked.add_(1)
        if norm.momentum is None:
            momentum = 1.0 / float(norm.num_batches_tracked)
    use_batch = norm.training or norm.running_mean is None
    return F.batch_norm(
        rows, norm.running_mean, norm.running_var, norm.weight, norm.bias, use_batch, momentum, norm.eps
    )


def _today_layer(layer: STGCNLayer, x: torch.Tensor) -> torch.Tensor:
    """Today's :class:`STGCNLayer` forward: ``(T*J, B, C_in)`` -> ``(T*J, B, C_out)``."""
    nodes, batch, _ = x.shape
    conv, norm, drop = layer.mix[0], layer.mix[1], layer.mix[2]
    h = (layer.graph.operator().t() @ x.reshape(nodes, -1)).reshape(nodes * batch, -1)
    h = _batch_norm(norm, F.linear(h, conv.weight.flatten(1), conv.bias))
    if drop.p > 0 and layer.training:
        noise = torch.empty((batch, h.shape[1], nodes), dtype=h.dtype).bernoulli_(1.0 - drop.p)
        h = h * noise.div_(1.0 - drop.p).permute(2, 0, 1).reshape(h.shape)
    rows = x.reshape(nodes * batch, -1)
    if isinstance(layer.residual, nn.Identity):
        res = rows
    else:
        res = _batch_norm(
            layer.residual[1], F.linear(rows, layer.residual[0].weight.flatten(1), layer.residual[0].bias)
        )
    return F.prelu(h + res, layer.act.weight).reshape(nodes, batch, -1)


def _today_tcn(layer: TemporalCNNLayer, x: torch.Tensor) -> torch.Tensor:
    """Today's :class:`TemporalCNNLayer` forward (``nn.PReLU``): ``(B, T_in, C, J)`` -> ``(B, T_out, C, J)``.

    Kept here because the module's own now runs :func:`~manicast.forecast.stsgcn._prelu`.
    """
    return layer.act(layer.block(x))


def _decode(model: STSGCN, x: torch.Tensor, history: torch.Tensor) -> torch.Tensor:
    """The temporal CNN and the output: ``(B, T_hist, C, J)`` -> ``(B, T_fut, J, 3)``."""
    x = _today_tcn(model.decoder[0], x)
    for layer in model.decoder[1:]:
        x = _today_tcn(layer, x) + x
    future = x.permute(0, 1, 3, 2)
    if model.config.predict_offsets:
        future = future + history[:, -1:]
    return future


def today_forward(model: STSGCN, history: torch.Tensor) -> torch.Tensor:
    """Today's (node-major) STS-GCN forward with ``model``'s modules."""
    b, t, j, _ = history.shape
    x = history.permute(1, 2, 0, 3).reshape(t * j, b, 3)
    for layer in model.encoder:
        x = _today_layer(layer, x)
    return _decode(model, x.reshape(t, j, b, -1).permute(2, 0, 3, 1), history)


def _graph_nchw(layer: STGCNLayer, x: torch.Tensor, two_einsum: bool) -> torch.Tensor:
    """The release-layout graph convolution: ``(B, C, T, J)`` -> ``(B, C, T, J)``."""
    if two_einsum:
        x = torch.einsum("bctj,jts->bcsj", x, layer.graph.temporal)
        return torch.einsum("bctj,tjk->bctk", x, layer.graph.spatial)
    b, c, t, j = x.shape
    return (x.reshape(b, c, t * j) @ layer.graph.operator()).reshape(b, c, t, j)


def reference_forward(model: STSGCN, history: torch.Tensor, two_einsum: bool = False) -> torch.Tensor:
    """The ``(B, C, T, J)`` STS-GCN forward (the release's layout) with ``model``'s modules."""
    x = history.permute(0, 3, 1, 2)  # (B, T, J, C) -> (B, C, T, J)
    for layer in model.encoder:
        x = layer.act(layer.mix(_graph_nchw(layer, x, two_einsum)) + layer.residual(x))
    return _decode(model, x.permute(0, 2, 1, 3), history)
