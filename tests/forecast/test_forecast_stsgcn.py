"""STS-GCN's node-major forward against the previous ``(B, C, T, J)`` implementation it replaced.

The reference is ``benchmarks/bench_stsgcn.py``'s :func:`reference_forward` (the previous forward,
run with the same modules). In float64 the two agree to rounding, in training mode too: the same
dropout masks, BatchNorm statistics, running averages and gradients.
"""

from __future__ import annotations

import copy
import sys
from pathlib import Path

import pytest
import torch

from manicast.forecast.stsgcn import STSGCN, STSGCNConfig

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from bench_stsgcn import reference_forward  # noqa: E402


@pytest.fixture(autouse=True)
def _one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _pair(config: STSGCNConfig, seed: int) -> tuple[STSGCN, STSGCN, torch.Tensor]:
    torch.manual_seed(seed)
    model = STSGCN(config).double()
    history = torch.randn(16, config.history, config.joints, 3, dtype=torch.float64) * 0.3
    return model, copy.deepcopy(model), history


@pytest.mark.parametrize("config", [STSGCNConfig(), STSGCNConfig(dropout=0.5, predict_offsets=True)])
def test_training_step_equals_the_previous_layout(config):
    current, reference, history = _pair(config, seed=3)
    target = torch.randn(16, config.horizon, config.joints, 3, dtype=torch.float64)
    outputs = []
    for model, forward in ((current, STSGCN.forward), (reference, reference_forward)):
        model.train()
        torch.manual_seed(11)  # dropout draws its masks from here
        out = forward(model, history)
        (out - target).norm(dim=-1).mean().backward()
        outputs.append((out.detach(), torch.rand(3)))  # and leaves the generator in the same state
    torch.testing.assert_close(outputs[0][0], outputs[1][0], atol=1e-10, rtol=0)
    torch.testing.assert_close(outputs[0][1], outputs[1][1], atol=0, rtol=0)
    for (name, a), b in zip(current.named_parameters(), reference.parameters(), strict=True):
        torch.testing.assert_close(a.grad, b.grad, atol=1e-10, rtol=1e-8, msg=name)
    for (name, a), b in zip(current.named_buffers(), reference.buffers(), strict=True):
        torch.testing.assert_close(a, b, atol=1e-12, rtol=0, msg=name)  # running stats, batch counts


def test_eval_forward_equals_the_previous_layout_in_float32():
    current, reference, history = _pair(STSGCNConfig(), seed=4)
    for _ in range(3):  # non-trivial running statistics
        current.train()(history)
    reference.load_state_dict(current.state_dict())
    current, reference = current.float().eval(), reference.float().eval()
    with torch.no_grad():
        got, want = current(history.float()), reference_forward(reference, history.float())
    torch.testing.assert_close(got, want, atol=1e-6, rtol=0)


def test_dropout_masks_differ_between_seeds():
    # The equality above is not vacuous: with dropout on, another seed gives another output.
    current, _, history = _pair(STSGCNConfig(dropout=0.5), seed=5)
    current.train()
    outs = []
    for seed in (1, 2):
        torch.manual_seed(seed)
        outs.append(current(history))
    assert (outs[0] - outs[1]).abs().max() > 1e-3


def test_momentum_none_keeps_a_cumulative_average_like_batchnorm():
    current, reference, history = _pair(STSGCNConfig(), seed=6)
    for model in (current, reference):
        for module in model.modules():
            if isinstance(module, torch.nn.BatchNorm2d):
                module.momentum = None
    for scale in (1.0, 2.0, 0.5):
        torch.manual_seed(0)
        current.train()(history * scale)
        torch.manual_seed(0)
        reference_forward(reference.train(), history * scale)
    for (name, a), b in zip(current.named_buffers(), reference.buffers(), strict=True):
        torch.testing.assert_close(a, b, atol=1e-12, rtol=0, msg=name)
