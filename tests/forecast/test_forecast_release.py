"""Importing the paper's released checkpoints without the files: release-layout dicts with random weights.

The reference forward below is written from the description of the release's network in issue 13 (two
einsums per graph convolution, 1x1 convolution + BatchNorm, residual branch, PReLU; a temporal CNN with
the frames as channels), independently of :mod:`manicast.forecast.stsgcn` and of the key mapping in
:mod:`manicast.forecast.release`.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from manicast.cli import main
from manicast.forecast.checkpoint import load_checkpoint, read_metadata
from manicast.forecast.inference import FastForecaster
from manicast.forecast.registry import load_forecaster
from manicast.forecast.release import (
    RELEASE_RECIPES,
    describe_origin,
    import_release,
    release_source,
    release_state_to_stsgcn,
)
from manicast.skeleton import FORECAST_JOINTS

CHANNELS = (3, 64, 32, 64, 3)
T_HIST, T_FUT, EPS = 10, 25, 1e-5


@pytest.fixture(autouse=True)
def _one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _batchnorm(g: torch.Generator, prefix: str, n: int) -> dict[str, torch.Tensor]:
    return {
        f"{prefix}.weight": torch.empty(n).uniform_(0.5, 1.5, generator=g),
        f"{prefix}.bias": torch.empty(n).normal_(0.0, 0.1, generator=g),
        f"{prefix}.running_mean": torch.empty(n).normal_(0.0, 0.1, generator=g),
        f"{prefix}.running_var": torch.empty(n).uniform_(0.5, 2.0, generator=g),
        f"{prefix}.num_batches_tracked": torch.tensor(1234, dtype=torch.int64),
    }


def _uniform(g: torch.Generator, shape: tuple[int, ...], fan_in: int) -> torch.Tensor:
    bound = 1.0 / fan_in**0.5
    return torch.empty(shape).uniform_(-bound, bound, generator=g)


def release_state(seed: int = 0, joints: int = 7) -> dict[str, torch.Tensor]:
    """A state dict in the release's layout (key names and shapes from the issue), random weights."""
    g = torch.Generator().manual_seed(seed)
    state: dict[str, torch.Tensor] = {}
    for i, (cin, cout) in enumerate(zip(CHANNELS[:-1], CHANNELS[1:], strict=True)):
        p = f"st_gcnns.{i}"
        state[f"{p}.gcn.A"] = _uniform(g, (T_HIST, joints, joints), joints)  # (T, J, J) spatial
        state[f"{p}.gcn.T"] = _uniform(g, (joints, T_HIST, T_HIST), T_HIST)  # (J, T, T) temporal
        state[f"{p}.tcn.0.weight"] = _uniform(g, (cout, cin, 1, 1), cin)
        state[f"{p}.tcn.0.bias"] = _uniform(g, (cout,), cin)
        state.update(_batchnorm(g, f"{p}.tcn.1", cout))
        state[f"{p}.residual.0.weight"] = _uniform(g, (cout, cin, 1, 1), cin)
        state[f"{p}.residual.0.bias"] = _uniform(g, (cout,), cin)
        state.update(_batchnorm(g, f"{p}.residual.1", cout))
        state[f"{p}.prelu.weight"] = torch.empty(1).uniform_(0.1, 0.4, generator=g)
    for i in range(4):
        cin = T_HIST if i == 0 else T_FUT
        p = f"txcnns.{i}"
        state[f"{p}.block.0.weight"] = _uniform(g, (T_FUT, cin, 3, 3), cin * 9)
        state[f"{p}.block.0.bias"] = _uniform(g, (T_FUT,), cin * 9)
        state.update(_batchnorm(g, f"{p}.block.1", T_FUT))
        state[f"prelus.{i}.weight"] = torch.empty(1).uniform_(0.1, 0.4, generator=g)
    return state


def _bn(x: torch.Tensor, s: dict[str, torch.Tensor], p: str) -> torch.Tensor:
    shape = (1, -1, 1, 1)
    mean, var = s[f"{p}.running_mean"].view(shape), s[f"{p}.running_var"].view(shape)
    return (x - mean) / torch.sqrt(var + EPS) * s[f"{p}.weight"].view(shape) + s[f"{p}.bias"].view(shape)


def _prelu(x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
    return torch.where(x >= 0, x, a * x)


def _conv1x1(x: torch.Tensor, s: dict[str, torch.Tensor], p: str) -> torch.Tensor:
    return torch.einsum("oc,nctv->notv", s[f"{p}.weight"][:, :, 0, 0], x) + s[f"{p}.bias"].view(1, -1, 1, 1)


def release_forward(state: dict[str, torch.Tensor], x: torch.Tensor) -> torch.Tensor:
    """The release's eval-mode forward: ``(N, 3, T_hist, J)`` -> ``(N, T_fut, 3, J)``, in float64."""
    s = {k: v.double() if v.is_floating_point() else v for k, v in state.items()}
    x = x.double()
    for i in range(4):
        p = f"st_gcnns.{i}"
        res = _bn(_conv1x1(x, s, f"{p}.residual.0"), s, f"{p}.residual.1")
        y = torch.einsum("nctv,vtq->ncqv", x, s[f"{p}.gcn.T"])  # over time, per joint
        y = torch.einsum("nctv,tvw->nctw", y, s[f"{p}.gcn.A"])  # over joints, per frame
        y = _bn(_conv1x1(y, s, f"{p}.tcn.0"), s, f"{p}.tcn.1")
        x = _prelu(y + res, s[f"{p}.prelu.weight"])
    x = x.permute(0, 2, 1, 3)  # (N, C, T, V) -> (N, T, C, V)
    for i in range(4):
        p = f"txcnns.{i}"
        y = F.conv2d(x, s[f"{p}.block.0.weight"], s[f"{p}.block.0.bias"], padding=1)
        y = _prelu(_bn(y, s, f"{p}.block.1"), s[f"prelus.{i}.weight"])
        x = y if i == 0 else y + x
    return x


def pose_histories(batch: int = 6, seed: int = 1) -> np.ndarray:
    """``(B, 10, 7, 3)`` waist-relative metres: a standing upper body moving at up to 1 m/s."""
    rng = np.random.default_rng(seed)
    pose = np.array(
        [[0, 0, 0.45], [-0.05, 0.18, 0.40], [-0.05, -0.18, 0.40], [0, 0.22, 0.12], [0, -0.22, 0.12]]
        + [[0.15, 0.22, -0.05], [0.15, -0.22, -0.05]]
    )
    velocity = rng.uniform(-1, 1, (batch, 1, 7, 3)) / 25.0
    steps = np.arange(T_HIST).reshape(1, -1, 1, 1) - (T_HIST - 1)
    return (pose + velocity * steps + rng.normal(0, 0.01, (batch, T_HIST, 7, 3))).astype(np.float32)


def test_imported_model_equals_the_release_forward():
    state = release_state(seed=0)
    model = release_state_to_stsgcn(state, source="random")
    history = torch.from_numpy(pose_histories())
    expected = release_forward(state, history.permute(0, 3, 1, 2))  # (N, 25, 3, J)
    expected = expected.permute(0, 1, 3, 2)  # -> (N, 25, J, 3)
    assert float(expected.abs().max()) > 0.05  # a non-trivial output (metres)
    with torch.no_grad():
        got = model(history)
        got64 = model.double()(history.double())
    assert got.shape == (6, T_FUT, 7, 3)
    assert float((got.double() - expected).abs().max()) < 1e-6  # float32 model, metres
    assert float((got64 - expected).abs().max()) < 1e-10  # the same map, not an approximation
    # A different random file gives a different forecast (the weights really are used).
    with torch.no_grad():
        other = release_state_to_stsgcn(release_state(seed=1))(history)
    assert float((other - got).abs().max()) > 1e-3


def _save(state, path):
    torch.save(state, path)
    return path


def test_bad_release_files_name_the_key(tmp_path):
    good = release_state()
    missing = dict(good)
    del missing["txcnns.2.block.1.running_var"]
    with pytest.raises(ValueError, match=r"state_dict\.txcnns\.2\.block\.1\.running_var: expected .* absent"):
        release_state_to_stsgcn(missing)
    extra = {**good, "st_gcnns.0.gcn.Z": torch.zeros(7, 7, 10, 10)}
    with pytest.raises(ValueError, match=r"state_dict\.st_gcnns\.0\.gcn\.Z: not a parameter"):
        release_state_to_stsgcn(extra)
    shape = {**good, "st_gcnns.2.tcn.0.weight": torch.zeros(64, 32, 3, 3)}
    with pytest.raises(
        ValueError,
        match=r"st_gcnns\.2\.tcn\.0\.weight: expected shape \(64, 32, 1, 1\), found \(64, 32, 3, 3\)",
    ):
        release_state_to_stsgcn(shape)
    with pytest.raises(ValueError, match=r"st_gcnns\.0\.gcn\.A: .* for 5 joints .* J = 7 joints"):
        release_state_to_stsgcn(release_state(joints=5))
    frames = {**good, "st_gcnns.0.gcn.A": torch.zeros(12, 7, 7)}
    with pytest.raises(ValueError, match=r"st_gcnns\.0\.gcn\.A: .*T_hist = 12 frames"):
        release_state_to_stsgcn(frames)
    nan = {**good, "prelus.1.weight": torch.tensor([float("nan")])}
    with pytest.raises(ValueError, match=r"prelus\.1\.weight: holds non-finite values"):
        release_state_to_stsgcn(nan)
    # The same errors from the file importer, naming the file; nothing is written.
    path = _save(release_state(joints=5), tmp_path / "five")
    with pytest.raises(ValueError, match="five: st_gcnns.0.gcn.A"):
        import_release(path, "base", tmp_path / "out.pt")
    assert not (tmp_path / "out.pt").exists()
    with pytest.raises(ValueError, match="recipe: expected one of"):
        import_release(_save(good, tmp_path / "good"), "manicast-t", tmp_path / "out.pt")
    with pytest.raises(FileNotFoundError, match="absent_file"):
        import_release(tmp_path / "absent_file", "base", tmp_path / "out.pt")
    (tmp_path / "garbage").write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match="garbage: not a readable PyTorch state dict"):
        import_release(tmp_path / "garbage", "base", tmp_path / "out.pt")


def test_import_writes_a_self_describing_checkpoint(tmp_path):
    src = _save(release_state(seed=3), tmp_path / "manicastW")
    out = import_release(src, "manicast-w", tmp_path / "ckpt" / "mw.pt")
    model, meta = load_checkpoint(out)
    assert (meta.architecture, meta.recipe, meta.heading, meta.normalisation) == (
        "stsgcn",
        "manicast-w",
        "none",
        "none",
    )
    assert meta.joints == FORECAST_JOINTS
    assert (meta.model_rate_hz, meta.history, meta.horizon) == (25.0, 10, 25)
    source = release_source(meta)
    assert source is not None
    assert source["sha256"] == hashlib.sha256(src.read_bytes()).hexdigest()
    assert (source["file_name"], source["release_model"]) == ("manicastW", "manicastW")
    assert source["file"] == str(src.resolve())
    assert (
        describe_origin(meta)
        == f"ManiCast release manicast-w (CoMaD (real episodes)), sha256 {source['sha256'][:12]}"
    )
    history = torch.from_numpy(pose_histories())
    with torch.no_grad():
        assert torch.equal(model(history), release_state_to_stsgcn(release_state(seed=3))(history))
    # An existing output is refused unless asked for; an imported checkpoint is not a release file.
    with pytest.raises(ValueError, match="mw.pt: out: exists already"):
        import_release(src, "manicast-w", out)
    import_release(src, "manicast-w", out, overwrite=True)
    with pytest.raises(ValueError, match="already a manicast checkpoint"):
        import_release(out, "base", tmp_path / "again.pt")
    assert RELEASE_RECIPES == ("base", "scratch", "finetuned", "manicast", "manicast-w")


def test_a_raw_release_file_says_to_import_it(tmp_path):
    raw = _save(release_state(), tmp_path / "base")
    for load in (load_checkpoint, load_forecaster):
        with pytest.raises(
            ValueError, match=r"base: format: a raw ManiCast release .*manicast import release"
        ):
            load(raw)


def test_fast_path_of_an_imported_model(tmp_path):
    out = import_release(_save(release_state(seed=5), tmp_path / "finetuned"), "finetuned", tmp_path / "f.pt")
    eager = load_forecaster(out)
    fast = load_forecaster(out, fast=True)
    assert isinstance(fast, FastForecaster) and fast.name == "finetuned" and fast.heading == "none"
    history = pose_histories(batch=4, seed=2)
    assert np.abs(fast.forecast(history) - eager.forecast(history)).max() < 1e-5
    assert fast.max_abs_diff_m < 1e-5


# Every command takes an imported checkpoint: on the quick generated data set.


@pytest.fixture(scope="module")
def quick_data(tmp_path_factory):
    from manicast.data.synth.generate import generate_dataset

    root = tmp_path_factory.mktemp("quick")
    generate_dataset(root, quick=True)
    return root


@pytest.fixture(scope="module")
def imported_base(tmp_path_factory):
    root = tmp_path_factory.mktemp("release")
    raw = _save(release_state(seed=7), root / "base")
    out = root / "release-base.pt"
    assert main(["import", "release", str(raw), "--recipe", "base", "--out", str(out)]) == 0
    return out


def test_import_command(imported_base, tmp_path, capsys):
    meta = read_metadata(imported_base)
    assert meta.recipe == "base" and release_source(meta)["file_name"] == "base"
    raw = _save(release_state(seed=7), tmp_path / "scratch")
    out = tmp_path / "s.pt"
    assert main(["import", "release", str(raw), "--recipe", "scratch", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "scratch:" in printed and hashlib.sha256(raw.read_bytes()).hexdigest() in printed
    assert main(["import", "release", str(raw), "--recipe", "scratch", "--out", str(out)]) == 1
    assert "exists already" in capsys.readouterr().err
    assert main(["import", "release", str(raw), "--recipe", "scratch", "--out", str(out), "--force"]) == 0
    bad = _save(release_state(joints=5), tmp_path / "five")
    assert main(["import", "release", str(bad), "--recipe", "base", "--out", str(tmp_path / "x.pt")]) == 1
    assert "st_gcnns.0.gcn.A" in capsys.readouterr().err


def test_eval_forecast_with_an_imported_checkpoint(quick_data, imported_base, tmp_path, capsys):
    out = tmp_path / "eval"
    args = ["eval", "forecast", "--data", str(quick_data), "--checkpoints", str(imported_base)]
    assert main([*args, "--baselines", "cur", "--tasks", "handover", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(summary) == {"cur", "base"}
    assert all(np.isfinite(v) and v > 0 for v in summary["base"].values())
    assert json.loads((out / "config.json").read_text())["headings"]["base"] == "none"
    raw = tmp_path / "raw_base"
    torch.save(release_state(), raw)
    assert main(["eval", "forecast", "--data", str(quick_data), "--checkpoints", str(raw)]) == 1
    assert "manicast import release" in capsys.readouterr().err


def test_eval_plan_with_an_imported_checkpoint(quick_data, imported_base, tmp_path, capsys):
    out = tmp_path / "plan"
    args = ["eval", "plan", "--data", str(quick_data), "--task", "handover"]
    args += ["--forecasters", f"release={imported_base}", "--particles", "8", "--segments", "events"]
    assert main([*args, "--out", str(out), "--json", "--no-progress"]) == 0
    table = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert table["models"] == ["cur", "release"]
    assert len(list((out / "recordings").rglob("*.npz"))) == 2


def test_fine_tune_from_an_imported_base(quick_data, imported_base, tmp_path, capsys):
    from manicast.forecast.training import recipe_config, train

    quick = ["--epochs", "1", "--steps-per-epoch", "1", "--batch-size", "32", "--no-progress"]
    out = tmp_path / "manicast"
    args = [
        "train",
        "manicast",
        "--data",
        str(quick_data),
        "--init",
        str(imported_base),
        "--tasks",
        "handover",
    ]
    assert main([*args, "--out", str(out), *quick]) == 0
    assert "checkpoint:" in capsys.readouterr().out
    meta = read_metadata(out / "best.pt")
    assert meta.recipe == "manicast" and meta.heading == "none"
    config = json.loads((out / "config.json").read_text())
    assert config["init"] == str(imported_base)
    # The library call that `reproduce --base` makes.
    config = recipe_config(
        "finetuned", quick=True, epochs=1, steps_per_epoch=1, batch_size=32, tasks=("handover",)
    )
    result = train(config, quick_data, tmp_path / "finetuned", init=imported_base, progress=False)
    assert result.best_checkpoint.is_file()
    # A raw release file as --init: one clear line saying what to do.
    raw = _save(release_state(), tmp_path / "raw")
    args = ["train", "manicast", "--data", str(quick_data), "--init", str(raw), "--tasks", "handover"]
    assert main([*args, "--out", str(tmp_path / "x"), *quick]) == 1
    assert "manicast import release" in capsys.readouterr().err


class _OffByATenthMillimetre(FastForecaster):
    def _run_onnx(self, history):
        return super()._run_onnx(history) + np.float32(1e-4)


def test_fast_path_check_still_refuses_a_wrong_session():
    model = release_state_to_stsgcn(release_state(seed=5))
    with pytest.raises(ValueError, match="differs from eager by .* float32 rounding"):
        _OffByATenthMillimetre(model)


def test_describe_origin_of_one_of_our_checkpoints(tmp_path):
    from manicast.forecast.checkpoint import save_checkpoint
    from manicast.forecast.stsgcn import STSGCN

    path = save_checkpoint(
        tmp_path / "b.pt", STSGCN(), {"recipe": "base", "data_path": "data/corpus", "seed": 2}
    )
    meta = read_metadata(path)
    assert release_source(meta) is None
    assert describe_origin(meta) == "manicast base, trained on data/corpus (seed 2)"
