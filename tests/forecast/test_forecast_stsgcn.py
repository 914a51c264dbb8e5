"""The fast STS-GCN forward against today's implementation it replaced (and the release's layout).

The references live in ``benchmarks/_stsgcn_today.py``: :func:`today_forward` (the node-major forward
before the fast one, the benchmark's baseline) and :func:`reference_forward` (the ``(B, C, T, J)``
layout of the release). Both run the model's own modules, so one set of weights goes through all.
In float64 the fast forward equals today's to rounding in training mode (dropout off: the fast one
draws its masks differently), gradients, BatchNorm running statistics and batch counts included; in
float32 to a tolerance set by float32 rounding over the longest reduction.
"""

from __future__ import annotations

import copy
import math
import sys
from pathlib import Path

import pytest
import torch
import torch.nn.functional as F

from manicast.forecast.stsgcn import STSGCN, STSGCNConfig, _keep_mask, _prelu, keep_probability

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from _stsgcn_today import reference_forward, today_forward  # noqa: E402

CONFIGS = [
    STSGCNConfig(dropout=0.0),  # the paper's channels 3 -> 64 -> 32 -> 64 -> 3
    STSGCNConfig(dropout=0.0, predict_offsets=True),
    # an identity residual (16 -> 16) and two narrowing layers (16 -> 4 -> 3), other sizes
    STSGCNConfig(joints=5, history=8, horizon=12, channels=(3, 16, 16, 4, 3), tcn_layers=2, dropout=0.0),
]


@pytest.fixture(autouse=True)
def _one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _pair(config: STSGCNConfig, seed: int, dtype: torch.dtype) -> tuple[STSGCN, STSGCN, torch.Tensor]:
    torch.manual_seed(seed)
    model = STSGCN(config).to(dtype)
    history = torch.randn(16, config.history, config.joints, 3, dtype=dtype) * 0.3
    return model, copy.deepcopy(model), history


def _train_step(model: STSGCN, forward, history: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    model.train()
    out = forward(model, history)
    (out - target).norm(dim=-1).mean().backward()
    return out.detach()


@pytest.mark.parametrize("config", CONFIGS)
def test_training_step_equals_today_in_float64(config):
    fast, today, history = _pair(config, seed=3, dtype=torch.float64)
    target = torch.randn(16, config.horizon, config.joints, 3, dtype=torch.float64)
    for _ in range(2):  # the second step starts from non-trivial running statistics and batch counts
        got = _train_step(fast, STSGCN.forward, history, target)
        want = _train_step(today, today_forward, history, target)
        torch.testing.assert_close(got, want, atol=1e-10, rtol=0)
    for (name, a), b in zip(fast.named_parameters(), today.parameters(), strict=True):
        torch.testing.assert_close(a.grad, b.grad, atol=1e-10, rtol=1e-8, msg=name)
    for (name, a), b in zip(fast.named_buffers(), today.buffers(), strict=True):
        torch.testing.assert_close(a, b, atol=1e-12, rtol=0, msg=name)  # running stats, batch counts


def test_training_step_equals_today_in_float32():
    # float32 rounds each of the ~B*T*J = 1120-term reductions to ~sqrt(1120) * 6e-8 relative; the
    # two orders of the graph and channel products differ by a few of those: 1e-4 of each tensor's norm.
    config = STSGCNConfig(dropout=0.0)
    fast, today, history = _pair(config, seed=4, dtype=torch.float32)
    target = history[:, -1:] + 0.05 * torch.randn(16, config.horizon, config.joints, 3)
    got = _train_step(fast, STSGCN.forward, history, target)
    want = _train_step(today, today_forward, history, target)
    assert float((got - want).norm()) <= 1e-5 * float(want.norm())
    total = math.sqrt(sum(float(p.grad.norm()) ** 2 for p in today.parameters()))
    for (name, a), b in zip(fast.named_parameters(), today.parameters(), strict=True):
        # conv biases before a training-mode BatchNorm have gradients of pure rounding: hence the floor
        assert float((a.grad - b.grad).norm()) <= 1e-4 * float(b.grad.norm()) + 1e-6 * total, name


def test_eval_forward_equals_today_and_the_release_layout_in_float32():
    fast, today, history = _pair(STSGCNConfig(), seed=5, dtype=torch.float64)
    for _ in range(3):  # non-trivial running statistics
        fast.train()(history)
    today.load_state_dict(fast.state_dict())
    fast, today = fast.float().eval(), today.float().eval()
    with torch.no_grad():
        got = fast(history.float())
        torch.testing.assert_close(got, today_forward(today, history.float()), atol=1e-5, rtol=0)
        torch.testing.assert_close(got, reference_forward(today, history.float()), atol=1e-5, rtol=0)
        torch.testing.assert_close(got, reference_forward(today, history.float(), True), atol=1e-5, rtol=0)


def test_the_comparisons_are_not_vacuous():
    # Another set of weights gives another output: the equalities above compare real functions.
    fast, _, history = _pair(STSGCNConfig(), seed=6, dtype=torch.float64)
    other, _, _ = _pair(STSGCNConfig(), seed=7, dtype=torch.float64)
    with torch.no_grad():
        assert (fast.eval()(history) - today_forward(other.eval(), history)).abs().max() > 1e-3


@pytest.mark.parametrize("p", [0.1, 0.5, 0.9])
def test_dropout_keeps_each_element_with_the_configured_probability(p):
    keep = keep_probability(p)
    assert abs(keep - (1 - p)) <= 0.5 / 65536 and keep * 65536 == round(keep * 65536)
    like = torch.empty(200_000)
    torch.manual_seed(0)
    mask = _keep_mask(p, like)
    assert mask.shape == like.shape and mask.dtype == like.dtype
    assert torch.unique(mask).tolist() == [0.0, pytest.approx(1.0 / keep, rel=1e-7)]  # mean 1
    kept = float((mask > 0).float().mean())
    assert abs(kept - keep) < 5 * math.sqrt(keep * (1 - keep) / like.numel())  # 5 sigma of a binomial
    # independent elements: neighbours (the four 16-bit draws of one random word) are uncorrelated
    pairs = (mask[:-1] > 0).float() * (mask[1:] > 0).float()
    assert abs(float(pairs.mean()) - keep**2) < 5 * math.sqrt(keep**2 * (1 - keep**2) / like.numel())
    torch.manual_seed(0)
    torch.testing.assert_close(_keep_mask(p, like), mask, atol=0, rtol=0)  # seeded: the same mask
    assert (_keep_mask(p, like) != mask).any()  # and the next draw another
    odd = torch.empty(3, 5, 7, dtype=torch.float64)  # not a multiple of four elements, float64
    assert _keep_mask(p, odd).shape == odd.shape and _keep_mask(p, odd).dtype == torch.float64


def test_dropout_is_on_in_training_only():
    model, _, history = _pair(STSGCNConfig(dropout=0.5), seed=8, dtype=torch.float32)
    outs = []
    for seed in (1, 2):
        torch.manual_seed(seed)
        outs.append(model.train()(history))
    assert (outs[0] - outs[1]).abs().max() > 1e-3
    with torch.no_grad():
        torch.testing.assert_close(model.eval()(history), model(history), atol=0, rtol=0)


def test_prelu_gradients_equal_aten_prelu():
    x = torch.randn(64, 5, dtype=torch.float64, requires_grad=True)
    slope = torch.tensor([0.3], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(_prelu, (x, slope))
    grad = torch.randn(64, 5, dtype=torch.float64)
    got = torch.autograd.grad(_prelu(x, slope), (x, slope), grad)
    want = torch.autograd.grad(F.prelu(x, slope), (x, slope), grad)
    for a, b in zip(got, want, strict=True):
        torch.testing.assert_close(a, b, atol=1e-12, rtol=1e-12)
    with torch.no_grad():
        torch.testing.assert_close(_prelu(x, slope), F.prelu(x, slope), atol=0, rtol=0)


def test_momentum_none_keeps_a_cumulative_average_like_batchnorm():
    fast, today, history = _pair(STSGCNConfig(dropout=0.0), seed=9, dtype=torch.float64)
    for model in (fast, today):
        for module in model.modules():
            if isinstance(module, torch.nn.BatchNorm2d):
                module.momentum = None
    for scale in (1.0, 2.0, 0.5):
        fast.train()(history * scale)
        today_forward(today.train(), history * scale)
    for (name, a), b in zip(fast.named_buffers(), today.buffers(), strict=True):
        torch.testing.assert_close(a, b, atol=1e-12, rtol=0, msg=name)


def _norm_layout(prefix: str, channels: int) -> dict[str, tuple[int, ...]]:
    names = ("weight", "bias", "running_mean", "running_var")
    return {**{f"{prefix}.{n}": (channels,) for n in names}, f"{prefix}.num_batches_tracked": ()}


def test_state_dict_layout_is_the_checkpoints_and_the_releases():
    # Existing checkpoints (ours and the imported release's, via manicast.forecast.release) store these
    # names and shapes; the fast forward reads the same parameters, so they must not change.
    t, j, t_out = 10, 7, 25
    want: dict[str, tuple[int, ...]] = {}
    for i, (c_in, c_out) in enumerate(zip((3, 64, 32, 64), (64, 32, 64, 3), strict=True)):
        p = f"encoder.{i}"
        want[f"{p}.graph.temporal"] = (j, t, t)
        want[f"{p}.graph.spatial"] = (t, j, j)
        want[f"{p}.mix.0.weight"], want[f"{p}.mix.0.bias"] = (c_out, c_in, 1, 1), (c_out,)
        want.update(_norm_layout(f"{p}.mix.1", c_out))
        want[f"{p}.residual.0.weight"], want[f"{p}.residual.0.bias"] = (c_out, c_in, 1, 1), (c_out,)
        want.update(_norm_layout(f"{p}.residual.1", c_out))
        want[f"{p}.act.weight"] = (1,)
    for i, f_in in enumerate((t, t_out, t_out, t_out)):
        p = f"decoder.{i}"
        want[f"{p}.block.0.weight"], want[f"{p}.block.0.bias"] = (t_out, f_in, 3, 3), (t_out,)
        want.update(_norm_layout(f"{p}.block.1", t_out))
        want[f"{p}.act.weight"] = (1,)
    got = {name: tuple(v.shape) for name, v in STSGCN().state_dict().items()}
    assert got == want
    assert got == {
        name: tuple(v.shape) for name, v in STSGCN(STSGCNConfig(predict_offsets=True)).state_dict().items()
    }


def test_decoder_prelu_gradients_equal_nn_prelu():
    # The temporal CNN layers run _prelu (the faster backward) on their nn.PReLU's slope.
    torch.manual_seed(10)
    model = STSGCN(STSGCNConfig(dropout=0.0)).double().train()
    layer = model.decoder[1]
    x = torch.randn(6, 25, 3, 7, dtype=torch.float64, requires_grad=True)
    grad = torch.randn(6, 25, 3, 7, dtype=torch.float64)
    got = torch.autograd.grad(layer(x), (x, layer.act.weight), grad)
    want = torch.autograd.grad(layer.act(layer.block(x)), (x, layer.act.weight), grad)
    for a, b in zip(got, want, strict=True):
        torch.testing.assert_close(a, b, atol=1e-12, rtol=1e-10)


def test_forecast_is_contiguous_and_gradcheck_of_a_small_network():
    # Numerical against analytic gradients of every parameter through the fast forward (training
    # mode: BatchNorm on batch statistics, which the running averages it updates do not change).
    config = STSGCNConfig(joints=3, history=4, horizon=5, channels=(3, 4, 3), tcn_layers=2, dropout=0.0)
    torch.manual_seed(11)
    model = STSGCN(config).double().train()
    history = torch.randn(3, 4, 3, 3, dtype=torch.float64) * 0.3
    assert model(history).is_contiguous()
    names = [name for name, _ in model.named_parameters()]

    def forward(*values: torch.Tensor) -> torch.Tensor:
        return torch.func.functional_call(model, dict(zip(names, values, strict=True)), (history,))

    leaves = tuple(p.detach().clone().requires_grad_() for p in model.parameters())
    assert torch.autograd.gradcheck(forward, leaves)
