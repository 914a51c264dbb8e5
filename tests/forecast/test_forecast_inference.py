import numpy as np
import pytest
import torch

from _forecast_data import one_torch_thread  # noqa: F401 (autouse fixture)
from manicast.forecast.bench import BenchConfig, bench_forecast
from manicast.forecast.checkpoint import save_checkpoint
from manicast.forecast.inference import FastForecaster, ModelForecaster, export_onnx
from manicast.forecast.protocol import Forecaster
from manicast.forecast.registry import load_forecaster
from manicast.forecast.stsgcn import STSGCN


def _trained_like_model(seed=0):
    """A model whose BatchNorm statistics and weights are not at their initial values."""
    torch.manual_seed(seed)
    model = STSGCN()
    model.train()
    with torch.no_grad():
        for _ in range(3):
            model(torch.randn(16, 10, 7, 3) * 0.3)  # moves the running statistics
        for p in model.parameters():
            p.add_(0.05 * torch.randn_like(p))
    return model


@pytest.fixture(scope="module")
def model():
    return _trained_like_model()


@pytest.fixture(scope="module", params=["onnxruntime", "torchscript"])
def fast(request, model):
    return FastForecaster(model, backend=request.param)


def test_fast_path_equals_eager_within_1e5_m(model, fast):
    eager = ModelForecaster(model)
    rng = np.random.default_rng(1)
    for batch in (1, 7):
        x = rng.normal(0, 0.3, size=(batch, 10, 7, 3)).astype(np.float32)
        out = fast.forecast(x)
        assert out.shape == (batch, 25, 7, 3) and out.dtype == np.float32
        assert np.abs(out - eager.forecast(x)).max() < 1e-5
    assert fast.max_abs_diff_m < 1e-5
    assert isinstance(fast, Forecaster)
    with pytest.raises(ValueError, match="10 frames"):
        fast.forecast(np.zeros((1, 9, 7, 3), np.float32))


def test_wrappers_leave_the_callers_model_alone(model, fast):
    # ``model`` is in training mode; building ``fast`` and an eager wrapper must not change that.
    ModelForecaster(model)
    assert model.training
    assert all(p.requires_grad for p in model.parameters())


def test_eager_forecaster_batches_large_inputs(model):
    x = np.random.default_rng(2).normal(0, 0.3, size=(11, 10, 7, 3)).astype(np.float32)
    whole = ModelForecaster(model, batch_size=4096).forecast(x)
    chunked = ModelForecaster(model, batch_size=3).forecast(x)
    np.testing.assert_allclose(whole, chunked, atol=1e-6)


def test_unknown_backend_is_refused(model):
    with pytest.raises(ValueError, match="backend"):
        FastForecaster(model, backend="tensorrt")


def test_onnx_export_is_a_valid_model(model):
    import onnx

    proto = onnx.load_from_string(export_onnx(model))
    onnx.checker.check_model(proto)
    assert [i.name for i in proto.graph.input] == ["history"]


def test_checkpoint_loads_as_a_named_forecaster(model, tmp_path):
    path = save_checkpoint(tmp_path / "m.pt", model, {"recipe": "manicast", "heading": "canonical"})
    for fast in (False, True):
        f = load_forecaster(path, fast=fast)
        assert f.name == "manicast" and f.heading == "canonical"
    assert load_forecaster(path, heading="none", name="mine").heading == "none"
    x = np.random.default_rng(3).normal(0, 0.3, size=(2, 10, 7, 3)).astype(np.float32)
    np.testing.assert_allclose(
        load_forecaster(path).forecast(x), ModelForecaster(model).forecast(x), atol=1e-6
    )
    with pytest.raises(ValueError, match="horizon"):
        load_forecaster(path, expected={"horizon": 50})


def test_bench_reports_the_documented_fields(model):
    result = bench_forecast(BenchConfig(iterations=20, warmup=2, train_steps=1, train_batch=8), model)
    for key in ("eager_ms", "fast_ms"):
        assert set(result[key]) == {"median", "p99"} and result[key]["median"] > 0
    assert result["speedup"] == pytest.approx(result["eager_ms"]["median"] / result["fast_ms"]["median"])
    assert result["max_abs_diff_m"] < 1e-5
    assert result["train_windows_per_s"] > 0
    assert result["parameters"] == 34_131


def test_bench_forecast_does_not_touch_the_model(model):
    before = {k: v.clone() for k, v in model.state_dict().items()}
    bench_forecast(BenchConfig(iterations=5, warmup=1, train_batch=4, train_steps=1), model=model)
    for k, v in model.state_dict().items():
        assert torch.equal(v, before[k]), k


def test_fast_path_of_the_offset_variant():
    from manicast.forecast.stsgcn import STSGCNConfig

    torch.manual_seed(4)
    model = STSGCN(STSGCNConfig(predict_offsets=True))
    x = np.random.default_rng(5).normal(0, 0.3, size=(2, 10, 7, 3)).astype(np.float32)
    out = FastForecaster(model).forecast(x)
    assert np.abs(out - ModelForecaster(model).forecast(x)).max() < 1e-5


def test_an_empty_batch_gives_an_empty_forecast(model, fast):
    empty = np.zeros((0, 10, 7, 3), np.float32)
    for forecaster in (fast, ModelForecaster(model)):
        out = forecaster.forecast(empty)
        assert out.shape == (0, 25, 7, 3) and out.dtype == np.float32


def test_absurd_coordinates_are_refused_with_the_plausibility_limit(model, fast):
    from manicast.data.plausibility import PlausibilityLimits, using_limits
    from manicast.forecast.baselines import ConstantVelocity, CurrentPose
    from manicast.forecast.protocol import WorldForecaster
    from manicast.planner.mpc import ArmMPCConfig

    x = np.random.default_rng(6).normal(0, 0.3, size=(2, 10, 7, 3)).astype(np.float32)
    x[1, 4, 3, 2] = 1e30
    for forecaster in (fast, ModelForecaster(model), CurrentPose(), ConstantVelocity()):
        with pytest.raises(ValueError, match=r"history .*index \(1, 4, 3, 2\): 1e\+30 m, beyond 100 m"):
            forecaster.forecast(x)
    # In the world frame: 1e30 m everywhere is ~0 m from a waist at 1e30 m, so the world input is checked.
    world = np.full((1, 10, 7, 3), 1e30, np.float32)
    with pytest.raises(ValueError, match="history_world .*1e\\+30 m"):
        WorldForecaster(CurrentPose()).forecast(world, np.full((1, 3), 1e30, np.float32))
    # One definition: the readers' limit, which the planner also applies to forecasts.
    assert ArmMPCConfig().max_human_coordinate_m == PlausibilityLimits().max_abs_position_m
    with using_limits(PlausibilityLimits(max_abs_position_m=1e31)):
        assert CurrentPose().forecast(x).shape == (2, 25, 7, 3)
    x[1, 4, 3, 2] = np.nan
    with pytest.raises(ValueError, match=r"non-finite value at index \(1, 4, 3, 2\)"):
        CurrentPose().forecast(x)
