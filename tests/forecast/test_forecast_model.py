import numpy as np
import pytest
import torch

from _forecast_data import one_torch_thread  # noqa: F401 (autouse fixture)
from manicast.forecast import STSGCN, STSGCNConfig, WorldForecaster, count_parameters
from manicast.forecast.protocol import Forecaster, check_history


def test_parameter_count_matches_manicast_within_ten_percent():
    # The release's STS-GCN for 7 joints has about 34k parameters.
    n = count_parameters(STSGCN())
    assert abs(n - 34_000) / 34_000 < 0.10
    assert n == 34_131  # the exact count of the layer recipe (guards accidental changes)


def test_forward_shapes_and_batch_independence_in_eval():
    torch.manual_seed(0)
    model = STSGCN().eval()
    x = torch.randn(5, 10, 7, 3)
    with torch.no_grad():
        y = model(x)
        y0 = model(x[:1])
    assert y.shape == (5, 25, 7, 3)
    assert torch.allclose(y[:1], y0, atol=1e-6)


def test_wrong_input_shape_names_expected_shape():
    with pytest.raises(ValueError, match=r"\(B, 10, 7, 3\)"):
        STSGCN()(torch.zeros(2, 7, 10, 3))


def test_other_sizes_follow_the_config():
    cfg = STSGCNConfig(joints=5, history=8, horizon=12)
    y = STSGCN(cfg).eval()(torch.zeros(3, 8, 5, 3))
    assert y.shape == (3, 12, 5, 3)


@pytest.mark.parametrize(
    "kwargs",
    [{"channels": (2, 64, 3)}, {"tcn_kernel": 2}, {"dropout": 1.0}, {"joints": 0}, {"channels": (3,)}],
)
def test_config_rejects_bad_values(kwargs):
    with pytest.raises(ValueError, match="STSGCNConfig"):
        STSGCNConfig(**kwargs)


def test_config_round_trips_through_dict():
    cfg = STSGCNConfig(dropout=0.2)
    assert STSGCNConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="unknown"):
        STSGCNConfig.from_dict({**cfg.to_dict(), "layers": 9})


def test_model_can_fit_a_small_batch():
    # Behavioural check that gradients reach every part: the loss falls when fitting 8 windows.
    torch.manual_seed(0)
    model = STSGCN()
    x = torch.randn(8, 10, 7, 3) * 0.1
    y = x[:, -1:].repeat(1, 25, 1, 1)
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    losses = []
    for _ in range(40):
        opt.zero_grad()
        loss = torch.linalg.norm(model(x) - y, dim=-1).mean()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.3 * losses[0]
    assert all(p.grad is not None for p in model.parameters())


class _HoldLast:
    name = "hold"
    heading = "canonical"

    def forecast(self, history):
        return np.repeat(history[:, -1:], 25, axis=1)


def test_world_forecaster_maps_frames_back():
    rng = np.random.default_rng(0)
    hist = rng.normal(size=(3, 10, 7, 3)).astype(np.float32)
    waist = rng.normal(size=(3, 3)).astype(np.float32)
    assert isinstance(_HoldLast(), Forecaster)
    world = WorldForecaster(_HoldLast()).forecast(hist, waist)
    # Holding the last pose is frame-independent: the world forecast is the last world pose.
    np.testing.assert_allclose(world, np.repeat(hist[:, -1:], 25, axis=1), atol=1e-5)


def test_check_history_rejects_nan_and_bad_shapes():
    h = np.zeros((1, 10, 7, 3), np.float32)
    h[0, 2, 3, 1] = np.nan
    with pytest.raises(ValueError, match=r"\(0, 2, 3, 1\)"):
        check_history(h)
    with pytest.raises(ValueError, match="10 frames"):
        check_history(np.zeros((1, 9, 7, 3)), frames=10)


def test_graph_operator_equals_temporal_then_spatial_einsums():
    # The STS-GCN paper's separable form: mix frames per joint with (J, T, T), then joints per frame
    # with (T, J, J). The module applies both as one (T*J, T*J) matrix; it must be the same map.
    from manicast.forecast.stsgcn import SpaceTimeGraphConv

    torch.manual_seed(1)
    g = SpaceTimeGraphConv(frames=10, joints=7)
    x = torch.randn(4, 5, 10, 7)
    two_step = torch.einsum("bctj,jts->bcsj", x, g.temporal)
    two_step = torch.einsum("bctj,tjk->bctk", two_step, g.spatial)
    nodes_first = x.permute(2, 3, 0, 1).reshape(70, 20)  # the module's (T*J, R) layout
    got = g(nodes_first).reshape(10, 7, 4, 5).permute(2, 3, 0, 1)
    torch.testing.assert_close(got, two_step, atol=1e-5, rtol=1e-5)


def test_offset_variant_adds_the_last_observed_pose():
    torch.manual_seed(2)
    plain = STSGCN().eval()
    offsets = STSGCN(STSGCNConfig(predict_offsets=True)).eval()
    offsets.load_state_dict(plain.state_dict())  # same parameters, same count
    x = torch.randn(3, 10, 7, 3)
    with torch.no_grad():
        torch.testing.assert_close(offsets(x) - plain(x), x[:, -1:].expand(3, 25, 7, 3), atol=1e-5, rtol=0)
    assert count_parameters(offsets) == count_parameters(plain)
    with pytest.raises(ValueError, match="predict_offsets"):
        STSGCNConfig(predict_offsets=1)


def test_a_fresh_offset_variant_forecasts_the_current_pose_and_learns():
    torch.manual_seed(3)
    model = STSGCN(STSGCNConfig(predict_offsets=True))
    x = torch.randn(16, 10, 7, 3) * 0.3
    for mode in (model.train, model.eval):  # BatchNorm scales start at 0: no offset in either mode
        mode()
        with torch.no_grad():
            torch.testing.assert_close(model(x), x[:, -1:].expand(16, 25, 7, 3), atol=0, rtol=0)
    # It is not stuck there: one gradient step moves the forecast off the current pose.
    model.train()
    target = x[:, -1:].expand(16, 25, 7, 3) + 0.1
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-2)
    for _ in range(2):
        optimizer.zero_grad()
        torch.nn.functional.mse_loss(model(x), target).backward()
        optimizer.step()
    model.eval()
    with torch.no_grad():
        assert (model(x) - x[:, -1:]).abs().max() > 1e-4


def test_release_style_loss_is_ours_up_to_the_weight_normalisation():
    from manicast.forecast.bench import _release_loss
    from manicast.forecast.training.loss import joint_weights, weighted_mpjpe

    torch.manual_seed(4)
    pred, target = torch.randn(6, 25, 7, 3), torch.randn(6, 25, 7, 3)
    ones, wrists = joint_weights(1.0), joint_weights(5.0)
    torch.testing.assert_close(_release_loss(pred, target, ones), weighted_mpjpe(pred, target, ones))
    # The release averages w_j d_j over joints; we divide by sum_j w_j: a factor 15/7 for wrists 5.
    torch.testing.assert_close(
        _release_loss(pred, target, wrists), weighted_mpjpe(pred, target, wrists) * 15.0 / 7.0
    )


def test_compare_train_loops_times_both_loops_on_copies():
    from manicast.forecast.bench import compare_train_loops

    torch.manual_seed(5)
    model = STSGCN(STSGCNConfig(channels=(3, 8, 3), tcn_layers=2))
    before = {k: v.clone() for k, v in model.state_dict().items()}
    result = compare_train_loops(model, batch_size=16, steps=2, warmup=1, num_windows=64)
    assert set(result) == {
        "release_windows_per_s",
        "manicast_windows_per_s",
        "release_step_ms",
        "manicast_step_ms",
        "speedup",
    }
    assert all(np.isfinite(v) and v > 0 for v in result.values())
    assert result["speedup"] == pytest.approx(result["release_step_ms"] / result["manicast_step_ms"])
    assert all(torch.equal(before[k], v) for k, v in model.state_dict().items())  # the original is untouched
    with pytest.raises(ValueError, match="batch_size <= num_windows"):
        compare_train_loops(model, batch_size=128, num_windows=64)
