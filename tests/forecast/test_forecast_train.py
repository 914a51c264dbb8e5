from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
import torch

from forecast_train_episodes import TINY_MODEL, comad_episodes, corpus_episodes, make_episode
from manicast.conventions import canonical_task
from manicast.data.windows import (
    AlternatingTransitionSampler,
    WindowConfig,
    make_window_set,
    random_transition_mask,
    shuffled_transition_mask,
)
from manicast.forecast.checkpoint import load_checkpoint, read_metadata
from manicast.forecast.mlp import MLPConfig
from manicast.forecast.training import (
    RECIPE_NAMES,
    RECIPES,
    TrainConfig,
    clear_prepared_cache,
    deviations,
    measure_train_throughput,
    prepare_data,
    read_log,
    recipe_config,
    scale_milestones,
    train,
)
from manicast.forecast.training.config import PAPER_MILESTONES
from manicast.forecast.training.loss import (
    forecast_loss,
    joint_weights,
    per_window_forecast_loss,
    per_window_weighted_error,
    step_weights,
    weighted_mpjpe,
)
from manicast.forecast.transition_costs import (
    TransitionCostConfig,
    cost_transitions,
    handover_cmax,
    stirring_cmax,
    table_setting_cmax,
)
from manicast.skeleton import WRIST_INDICES

FAST = {"model": TINY_MODEL, "batch_size": 64, "eval_batch_size": 512}


@pytest.fixture(autouse=True)
def _one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def base_run(tmp_path_factory):
    """A tiny base model pre-trained on a one-person corpus (shared by the fine-tuning tests)."""
    out = tmp_path_factory.mktemp("base") / "run"
    return train(recipe_config("base", epochs=3, **FAST), corpus_episodes(), out)


# ----------------------------------------------------------------------------------------------
# Recipes and configs


def test_recipes_carry_the_paper_hyper_parameters():
    assert set(RECIPES) == set(RECIPE_NAMES)
    for name, cfg in RECIPES.items():
        assert (cfg.epochs, cfg.batch_size, cfg.weight_decay, cfg.clip_grad_norm) == (50, 256, 1e-5, None)
        assert cfg.recipe == name and cfg.heading == "none" and cfg.transitions == "annotated"
    for name in ("base", "scratch"):
        assert (RECIPES[name].lr, RECIPES[name].milestones, RECIPES[name].gamma) == (
            1e-2,
            (15, 25, 35, 40),
            0.1,
        )
        assert not RECIPES[name].from_base
    assert RECIPES["base"].source == "corpus" and RECIPES["scratch"].source == "comad"
    fractions = {"finetuned": 0.0, "manicast": 0.5, "manicast-t": 1.0, "manicast-w": 0.5}
    for name, f in fractions.items():
        cfg = RECIPES[name]
        assert (cfg.lr, cfg.milestones, cfg.from_base, cfg.source) == (1e-4, (), True, "comad")
        assert cfg.transition_fraction == f
        assert cfg.wrist_weight == (5.0 if name == "manicast-w" else 1.0)
        # The release's loop: a P step then a P_T step per iteration for ManiCast(-W).
        assert cfg.schedule == ("alternate" if f == 0.5 else "mixture")
    for cfg in RECIPES.values():
        assert (cfg.max_iterations, cfg.val_stride, cfg.model.predict_offsets) == (None, None, False)
        assert deviations(cfg) == {}  # the defaults are the paper's


def test_recipe_config_quick_profile_and_overrides():
    for name in RECIPE_NAMES:
        quick = recipe_config(name, quick=True)
        assert quick.quick and quick.max_iterations is not None and quick.steps_per_epoch is None
        assert sum(quick.iterations_per_epoch(10**6)) == quick.max_iterations  # a budget, not epochs
        assert quick.val_stride is not None
        # The quick profile's residual MLP for every learned model, recorded as a deviation.
        assert quick.architecture == "mlp" and recipe_config(name).architecture == "stsgcn"
        assert deviations(quick)["architecture"] == ["mlp", "stsgcn"]
    assert recipe_config("manicast", quick=True).schedule == "alternate"
    assert recipe_config("manicast", quick=True, lr=1e-4).lr == 1e-4
    # Fewer epochs: a shorter run with epochs of the same length (smoke runs).
    ft = recipe_config("finetuned", quick=True)
    one = recipe_config("finetuned", quick=True, epochs=1)
    assert one.max_iterations == round(ft.max_iterations / ft.epochs) and one.epochs == 1
    # An explicit epoch length replaces the budget.
    explicit = recipe_config("finetuned", quick=True, steps_per_epoch=3)
    assert (explicit.steps_per_epoch, explicit.max_iterations) == (3, None)
    # Stretching the epochs keeps the active schedule's shape.
    base = recipe_config("base", quick=True)
    assert recipe_config("base", quick=True, epochs=8).milestones == scale_milestones(
        base.milestones, 8, base.epochs
    )
    assert recipe_config("scratch", epochs=5).milestones == scale_milestones(PAPER_MILESTONES, 5)
    cfg = recipe_config("manicast-w", epochs=7, wrist_weight=3.0, seed=None)
    assert (cfg.epochs, cfg.milestones, cfg.wrist_weight, cfg.seed) == (7, (), 3.0, 0)
    assert recipe_config("base", epochs=100).milestones == (30, 50, 70, 80)
    assert recipe_config("base", epochs=10, milestones=(5,)).milestones == (5,)
    # The controls, as the reproduction asks for them.
    for control in ("random", "shuffled"):
        c = recipe_config("manicast", quick=True, seed=2, transitions=control)
        assert (c.transitions, c.seed, c.schedule) == (control, 2, "alternate")
        assert deviations(c)["transitions"] == [control, "annotated"]
    with pytest.raises(ValueError, match="unknown field 'colour'"):
        recipe_config("base", colour="red")
    with pytest.raises(ValueError, match="recipe: expected one of"):
        recipe_config("bigger")


def test_step_budget_spreads_iterations_over_epochs():
    cfg = recipe_config("scratch", epochs=3, max_iterations=10)
    assert cfg.iterations_per_epoch(5) == [4, 3, 3]
    assert recipe_config("scratch", epochs=2, steps_per_epoch=4).iterations_per_epoch(5) == [4, 4]
    assert recipe_config("scratch", epochs=2, batch_size=64).iterations_per_epoch(130) == [3, 3]
    with pytest.raises(ValueError, match="not both"):
        recipe_config("scratch", steps_per_epoch=3, max_iterations=10)
    with pytest.raises(ValueError, match="max_iterations must be >= epochs"):
        recipe_config("scratch", epochs=5, max_iterations=4)


def test_scale_milestones_keeps_the_shape():
    assert scale_milestones((15, 25, 35, 40), 50) == (15, 25, 35, 40)
    assert scale_milestones((15, 25, 35, 40), 6) == (2, 3, 4, 5)
    assert scale_milestones((15, 25, 35, 40), 3) == (1, 2)  # milestones at or after the end are dropped
    assert scale_milestones((15, 25, 35, 40), 1) == ()


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("transition_fraction", 1.5, "transition_fraction must be in"),
        ("epochs", 0, "epochs must be a positive int"),
        ("milestones", (5, 3), "milestones must be increasing"),
        ("heading", "sideways", "heading must be one of"),
        ("transitions", "vibes", "transitions must be one of"),
        ("tasks", ("cooking",), "unknown task .cooking."),
        ("tasks", ("stirring", "reactive_stirring"), "must be distinct tasks"),
        ("lr", -1.0, "lr must be > 0"),
        ("delta_percent", 0.0, "delta_percent must be in"),
        ("transition_fraction", 0.3, "schedule 'alternate' weighs P and P_T steps equally"),
        ("schedule", "round-robin", "schedule must be one of"),
        ("max_iterations", 0, "max_iterations must be None or an int >= 1"),
        ("val_stride", 0, "val_stride must be None or an int >= 1"),
        ("architecture", "transformer", "architecture must be one of"),
        ("model", {"width": 3}, "STSGCNConfig: unknown field 'width'"),
        ("model", MLPConfig(), "TrainConfig.model must be a STSGCNConfig for architecture 'stsgcn'"),
    ],
)
def test_train_config_rejects_bad_values(field, value, match):
    with pytest.raises(ValueError, match=match):
        dataclasses.replace(RECIPES["manicast"], **{field: value})


def test_task_aliases():
    assert canonical_task("stirring") == "reactive_stirring"
    assert RECIPES["base"].tasks == ("reactive_stirring", "handover", "table_setting")
    assert dataclasses.replace(RECIPES["scratch"], tasks=("stirring",)).tasks == ("reactive_stirring",)


# ----------------------------------------------------------------------------------------------
# Loss


def test_weighted_loss_is_normalised_by_the_sum_of_weights():
    target = torch.zeros(2, 25, 7, 3)
    pred = torch.zeros(2, 25, 7, 3)
    pred[..., 0] = torch.arange(7, dtype=torch.float32)  # joint j is j metres off
    pred[1] *= 2.0  # second window twice as far
    w = joint_weights(5.0)
    assert w.tolist() == [1, 1, 1, 1, 1, 5, 5]
    d = np.arange(7.0)
    expected = (d[:5].sum() + 5 * (d[5] + d[6])) / 15.0
    np.testing.assert_allclose(
        per_window_weighted_error(pred, target, w).numpy(), [expected, 2 * expected], rtol=1e-6
    )
    np.testing.assert_allclose(float(weighted_mpjpe(pred, target, w)), 1.5 * expected, rtol=1e-6)
    # Weights of 1 give the plain mean per-joint position error.
    assert math.isclose(float(weighted_mpjpe(pred, target, joint_weights(1.0))), 1.5 * d.mean(), rel_tol=1e-6)


def test_forecast_loss_without_options_is_the_weighted_mpjpe_bit_for_bit():
    gen = torch.Generator().manual_seed(3)
    pred, target = torch.randn(4, 25, 7, 3, generator=gen), torch.randn(4, 25, 7, 3, generator=gen)
    w = joint_weights(5.0)
    assert torch.equal(forecast_loss(pred, target, w), weighted_mpjpe(pred, target, w))
    assert torch.equal(per_window_forecast_loss(pred, target, w), per_window_weighted_error(pred, target, w))
    # With an option the loss changes (and grows: both options add or reweigh non-negative terms).
    assert float(forecast_loss(pred, target, w, velocity_weight=0.5)) > float(weighted_mpjpe(pred, target, w))


def test_velocity_term_of_a_constant_offset_is_the_first_step_only():
    # Every frame 3 m off along x: position error 3 at each of T frames; the displacements agree
    # except the first (from the last observed frame, common to both), which is 3 m off.
    T = 25
    target = torch.zeros(2, T, 7, 3)
    pred = target.clone()
    pred[..., 0] = 3.0
    w = joint_weights(1.0)
    for lam in (0.0, 0.5, 2.0):
        expected = 3.0 + lam * 3.0 / T
        np.testing.assert_allclose(
            per_window_forecast_loss(pred, target, w, velocity_weight=lam).numpy(), [expected] * 2, rtol=1e-6
        )


def test_velocity_term_of_a_linear_drift_is_the_drift_per_frame():
    # Frame t (0-based) off by (t + 1) * v, |v| = 0.5 m: position errors 0.5 (t + 1), mean 0.5 (T + 1) / 2;
    # every displacement (the first included) is v off: velocity error 0.5 at each frame.
    T, v = 25, torch.tensor([0.3, 0.0, 0.4])
    target = torch.randn(1, T, 7, 3, generator=torch.Generator().manual_seed(0))
    pred = target + (torch.arange(1, T + 1, dtype=torch.float32)[:, None, None] * v)[None]
    w = joint_weights(5.0)  # the same error at every joint: joint weights do not matter
    expected = 0.5 * (T + 1) / 2 + 1.5 * 0.5
    loss = forecast_loss(pred, target, w, velocity_weight=1.5)
    np.testing.assert_allclose(float(loss), expected, rtol=1e-5)


def test_step_weights_are_a_linear_ramp_of_mean_one():
    np.testing.assert_allclose(step_weights(5, 1.0).numpy(), [0.0, 0.5, 1.0, 1.5, 2.0], atol=1e-7)
    np.testing.assert_allclose(step_weights(5, -0.5).numpy(), [1.5, 1.25, 1.0, 0.75, 0.5], atol=1e-7)
    assert step_weights(5, 0.0).tolist() == [1.0] * 5
    assert step_weights(1, 1.0).tolist() == [1.0]
    for ramp in (-1.0, -0.3, 0.7):
        assert math.isclose(float(step_weights(25, ramp).mean()), 1.0, rel_tol=1e-6)
    for bad in (1.5, -1.01, math.nan):
        with pytest.raises(ValueError, match="ramp must be in"):
            step_weights(25, bad)
    with pytest.raises(ValueError, match="horizon must be >= 1"):
        step_weights(0, 0.5)


def test_step_ramp_reweighs_the_horizon_and_keeps_a_mean_distance():
    T = 25
    target = torch.zeros(1, T, 7, 3)
    pred = target.clone()
    pred[..., 0] = torch.arange(T, dtype=torch.float32)[:, None]  # frame t is t metres off
    w = joint_weights(1.0)
    # Uniform: mean t = 12. Ramp 1 (w_t = 2 t / 24): mean(w_t t) = (2 / 24) mean(t^2) = 49 / 3.
    # Ramp -1 (w_t = 2 - 2 t / 24): 2 * 12 - 49 / 3 = 23 / 3.
    cases = ((0.0, 12.0), (1.0, 49.0 / 3.0), (-1.0, 23.0 / 3.0), (0.5, 12.0 + 0.5 * (49.0 / 3.0 - 12.0)))
    for ramp, expected in cases:
        np.testing.assert_allclose(float(forecast_loss(pred, target, w, step_ramp=ramp)), expected, rtol=1e-6)
    # The same error at every frame: the mean weight is 1, so the ramp changes nothing.
    pred[..., 0] = 2.0
    for ramp in (-1.0, 0.4, 1.0):
        np.testing.assert_allclose(float(forecast_loss(pred, target, w, step_ramp=ramp)), 2.0, rtol=1e-6)


def test_both_loss_options_together():
    # Constant 3 m offset with ramp 1 over T = 5 frames (weights 0, .5, 1, 1.5, 2), velocity weight 1:
    # per-frame loss 3 + (3 at the first frame only); the first frame's weight is 0, so the mean is 3.
    T = 5
    target = torch.zeros(1, T, 7, 3)
    pred = target.clone()
    pred[..., 2] = 3.0
    w = joint_weights(1.0)
    np.testing.assert_allclose(float(forecast_loss(pred, target, w, 1.0, 1.0)), 3.0, rtol=1e-6)
    early = forecast_loss(pred, target, w, 1.0, -1.0)  # weights 2, 1.5, 1, .5, 0
    np.testing.assert_allclose(float(early), 3.0 + 2.0 * 3.0 / T, rtol=1e-6)
    for kwargs, match in (({"velocity_weight": -0.1}, "velocity_weight"), ({"step_ramp": 2.0}, "step_ramp")):
        with pytest.raises(ValueError, match=match):
            forecast_loss(pred, target, w, **kwargs)


@pytest.mark.parametrize(
    ("field", "bad"),
    [("velocity_weight", -0.5), ("velocity_weight", math.inf), ("step_ramp", 1.5), ("step_ramp", math.nan)],
)
def test_train_config_refuses_bad_loss_options(field, bad):
    with pytest.raises(ValueError, match=f"TrainConfig.{field} must be"):
        TrainConfig(**{field: bad})


def test_train_config_loss_options_default_to_the_paper_and_are_recorded():
    cfg = recipe_config("base", quick=True)
    assert (cfg.velocity_weight, cfg.step_ramp) == (0.0, 0.0)
    assert "velocity_weight" not in deviations(cfg) and "step_ramp" not in deviations(cfg)
    changed = recipe_config("base", quick=True, velocity_weight=1, step_ramp=-0.5)
    assert changed.to_dict()["velocity_weight"] == 1.0 and changed.to_dict()["step_ramp"] == -0.5
    assert deviations(changed)["velocity_weight"] == [1.0, 0.0]
    assert deviations(changed)["step_ramp"] == [-0.5, 0.0]


# ----------------------------------------------------------------------------------------------
# Runs


def test_base_run_writes_config_log_and_checkpoints(base_run):
    out = base_run.out_dir
    assert {p.name for p in out.iterdir()} >= {"config.json", "log.csv", "best.pt", "last.pt"}
    config = json.loads((out / "config.json").read_text())
    assert config["recipe"] == "base" and config["train_config"]["epochs"] == 3
    assert config["data"]["train_windows"] == base_run.num_train_windows > 0
    log = read_log(out / "log.csv")
    assert [row["epoch"] for row in log] == [0, 1, 2]
    assert log[-1]["train_loss_mm"] < log[0]["train_loss_mm"]  # it learns
    assert [row["lr"] for row in log] == pytest.approx([1e-2, 1e-3, 1e-4])  # milestones (1, 2) of 3 epochs
    best = min(range(3), key=lambda e: log[e]["val_loss_mm"])
    meta = read_metadata(out / "best.pt")
    assert (base_run.best_epoch, meta.epoch) == (best, best)
    assert meta.val_loss_mm == pytest.approx(log[best]["val_loss_mm"], rel=1e-5)
    assert read_metadata(out / "last.pt").epoch == 2
    assert (meta.recipe, meta.heading, meta.seed, meta.normalisation) == ("base", "none", 0, "none")
    assert meta.train_config["lr"] == 1e-2 and len(meta.data_fingerprint) == 32
    model, _ = load_checkpoint(out / "last.pt")
    for key, value in base_run.model.state_dict().items():
        assert torch.equal(model.state_dict()[key], value), key


def test_a_run_with_loss_options_trains_on_them_and_records_them(tmp_path):
    runs = {}
    for name, options in (("plain", {}), ("vel_ramp", {"velocity_weight": 1.0, "step_ramp": 0.5})):
        cfg = recipe_config("base", epochs=1, steps_per_epoch=4, **FAST, **options)
        runs[name] = train(cfg, corpus_episodes(), tmp_path / name)
    plain, vel = runs["plain"], runs["vel_ramp"]
    config = json.loads((vel.out_dir / "config.json").read_text())["train_config"]
    assert (config["velocity_weight"], config["step_ramp"]) == (1.0, 0.5)
    meta = read_metadata(vel.out_dir / "last.pt")
    assert (meta.train_config["velocity_weight"], meta.train_config["step_ramp"]) == (1.0, 0.5)
    assert meta.extra["deviations"]["velocity_weight"] == [1.0, 0.0]
    assert read_metadata(plain.out_dir / "last.pt").train_config["velocity_weight"] == 0.0
    # Same seed, same batches: the loss (hence the logged training loss and the weights) differ.
    assert vel.history[0]["train_loss_mm"] != plain.history[0]["train_loss_mm"]
    assert any(
        not torch.equal(a, b)
        for a, b in zip(plain.model.state_dict().values(), vel.model.state_dict().values(), strict=True)
    )


def test_a_directory_holding_a_run_is_not_overwritten(base_run):
    with pytest.raises(ValueError, match="already holds files"):
        train(recipe_config("base", epochs=1, **FAST), corpus_episodes(), base_run.out_dir)


def test_same_seed_same_weights_different_seed_different_weights(tmp_path):
    cfg = recipe_config("scratch", epochs=1, steps_per_epoch=3, **FAST)
    runs = [
        train(cfg, comad_episodes(), tmp_path / "a"),
        train(cfg, comad_episodes(), tmp_path / "b"),
        train(dataclasses.replace(cfg, seed=1), comad_episodes(), tmp_path / "c"),
    ]
    weights = [torch.cat([p.flatten() for p in r.model.state_dict().values()]) for r in runs]
    assert torch.equal(weights[0], weights[1])
    assert not torch.equal(weights[0], weights[2])


def test_fine_tuning_recipes_need_a_base_checkpoint(tmp_path, base_run):
    with pytest.raises(ValueError, match="init: recipe manicast fine-tunes a base checkpoint"):
        train(recipe_config("manicast", **FAST), comad_episodes(), tmp_path / "x")
    with pytest.raises(ValueError, match="init: recipe scratch trains from random weights"):
        train(
            recipe_config("scratch", **FAST), comad_episodes(), tmp_path / "y", init=base_run.best_checkpoint
        )


def test_init_with_another_heading_is_refused(tmp_path, base_run):
    cfg = recipe_config("finetuned", epochs=1, heading="canonical", **FAST)
    with pytest.raises(
        ValueError, match=r"best.pt: heading: checkpoint does not fit: expected 'canonical', found 'none'"
    ):
        train(cfg, comad_episodes(), tmp_path / "x", init=base_run.best_checkpoint)


def test_manicast_w_fine_tunes_from_base(tmp_path, base_run):
    cfg = recipe_config("manicast-w", epochs=2, **FAST)
    result = train(cfg, comad_episodes(), tmp_path / "mw", init=base_run.best_checkpoint)
    meta = read_metadata(result.best_checkpoint)
    assert meta.recipe == "manicast-w" and meta.extra["init"] == str(base_run.best_checkpoint)
    assert meta.train_config["wrist_weight"] == 5.0 and meta.tasks == ("handover",)
    assert meta.model_config == read_metadata(base_run.best_checkpoint).model_config
    log = read_log(result.out_dir / "log.csv")
    assert all(row["lr"] == pytest.approx(1e-4) for row in log)
    # The validation objective is the recipe's mixture of all and transition windows, wrist-weighted.
    assert all(np.isfinite(row["val_transition_mpjpe_mm"]) for row in log)


def test_manicast_takes_a_p_step_then_a_pt_step_per_iteration(tmp_path, base_run, monkeypatch):
    import manicast.forecast.training.loop as train_module

    episodes = comad_episodes()
    cfg = recipe_config("manicast", epochs=2, max_iterations=5, **FAST)
    data = prepare_data(cfg, episodes)
    n, n_t = len(data.train), int(data.train_transition.sum())
    assert 0 < n_t < n
    expected_t = n_t // math.ceil(n / cfg.batch_size)  # the release's P_T batch size
    key = {data.train.history[i].tobytes(): bool(data.train_transition[i]) for i in range(n)}
    steps = []  # (batch size, share of transition windows) of each optimizer step
    real_step = train_module.train_step

    def counting_step(model, optimizer, history, future, weights, clip):
        flags = [key[h.tobytes()] for h in history.numpy()]
        steps.append((len(flags), float(np.mean(flags))))
        return real_step(model, optimizer, history, future, weights, clip)

    monkeypatch.setattr(train_module, "train_step", counting_step)
    result = train(cfg, episodes, tmp_path / "m", init=base_run.best_checkpoint)
    assert len(steps) == result.optimizer_steps == 10  # 5 iterations, two steps each
    assert steps[0::2] == [(cfg.batch_size, steps[k][1]) for k in range(0, 10, 2)]  # P: all windows
    assert steps[1::2] == [(expected_t, 1.0)] * 5  # P_T: transition windows only
    assert result.windows_seen == {"all": 5 * cfg.batch_size, "transition": 5 * expected_t, "mixture": 0}
    assert [row["steps"] for row in read_log(result.out_dir / "log.csv")] == [6, 10]  # 3 + 2 iterations
    meta = read_metadata(result.best_checkpoint)
    assert meta.extra["schedule"] == "alternate" and meta.extra["optimizer_steps"] == 10
    assert meta.extra["transition_batch_size"] == expected_t
    # FineTuned, on the same budget: one P step per iteration.
    steps.clear()
    ft = train(
        recipe_config("finetuned", epochs=2, max_iterations=5, **FAST),
        episodes,
        tmp_path / "f",
        init=base_run.best_checkpoint,
    )
    assert ft.optimizer_steps == len(steps) == 5 and {b for b, _ in steps} == {cfg.batch_size}
    assert ft.windows_seen == {"all": 5 * cfg.batch_size, "transition": 0, "mixture": 0}


def test_alternating_sampler_streams_and_ranks():
    mask = np.zeros(1000, bool)
    mask[::7] = True  # 143 transition windows
    s = AlternatingTransitionSampler(mask, batch_size=64, seed=3)
    assert s.transition_batch_size == 143 // 16 and s.num_iterations == 16 and len(s) == 32
    batches = list(s)
    assert [b.size for b in batches] == [64, 8] * 16
    assert all(mask[b].all() for b in batches[1::2])
    # Each stream walks through a permutation: no window twice before every window was drawn.
    p = np.concatenate(batches[0::2])
    assert np.unique(p[:1000]).size == 1000
    t = np.concatenate(batches[1::2])
    assert np.unique(t[:143]).size == 128 and set(t) <= set(np.flatnonzero(mask))
    again = list(AlternatingTransitionSampler(mask, batch_size=64, seed=3))
    assert all((a == b).all() for a, b in zip(batches, again, strict=True))
    ranks = [list(AlternatingTransitionSampler(mask, 64, seed=3, rank=r, world_size=2)) for r in (0, 1)]
    for b, r0, r1 in zip(batches, *ranks, strict=True):
        np.testing.assert_array_equal(np.sort(np.concatenate([r0, r1])), np.sort(b))
    assert AlternatingTransitionSampler(mask, 64, transition_batch_size=5, num_iterations=2).__len__() == 4
    with pytest.raises(ValueError, match="needs transition windows"):
        AlternatingTransitionSampler(np.zeros(10, bool), 4)


def _stirring_and_handover():
    return comad_episodes("reactive_stirring", reaching_person="A", transitions=((3.0, 5.0), (8.0, 9.5))) + (
        comad_episodes("handover", first_seed=20)
    )


@pytest.mark.parametrize("control", ["random", "shuffled"])
def test_control_transitions_keep_the_size_and_lose_the_place(control):
    episodes = _stirring_and_handover()
    real = prepare_data(recipe_config("manicast", **FAST), episodes)
    cfg = recipe_config("manicast", transitions=control, **FAST)
    data = prepare_data(cfg, episodes)
    for split, mask, truth in (
        ("train", data.train_transition, real.train_transition),
        ("val", data.val_transition, real.val_transition),
    ):
        windows = getattr(data, split)
        assert not np.array_equal(mask, truth), split
        assert (mask & truth).sum() < truth.sum()
        groups = [windows.task] if control == "random" else [windows.episode, windows.person]
        keys = np.stack([g.astype(str) for g in groups], axis=1)
        for key in np.unique(keys, axis=0):
            in_group = (keys == key).all(axis=1)
            assert mask[in_group].sum() == truth[in_group].sum(), (split, key)
        # Only the reaching person's stirring windows can be transitions, as in the real P_T.
        stirring_b = (windows.task == "reactive_stirring") & (windows.person == "B")
        assert not mask[stirring_b].any()
    again = prepare_data(cfg, episodes)
    np.testing.assert_array_equal(again.train_transition, data.train_transition)
    other = prepare_data(dataclasses.replace(cfg, seed=1), episodes)
    assert not np.array_equal(other.train_transition, data.train_transition)
    assert data.fingerprint != real.fingerprint


def test_shuffled_transitions_keep_run_lengths():
    episode = make_episode(4, task="handover", persons=("A",), transitions=((2.0, 4.0), (6.0, 7.0)))
    windows = make_window_set([episode])
    eligible = np.ones(len(windows), bool)
    truth = windows.is_transition.copy()

    def runs(mask):
        edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
        return sorted(np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1))

    shuffled = [shuffled_transition_mask(windows, truth, eligible, seed) for seed in range(4)]
    placed = [m for m in shuffled if runs(m) == runs(truth)]  # runs that happen to touch merge
    assert len(placed) >= 2 and all(m.sum() == truth.sum() for m in shuffled)
    assert len({m.tobytes() for m in shuffled}) == 4
    random = random_transition_mask(windows, truth, eligible, seed=0)
    assert random.sum() == truth.sum() and not np.array_equal(random, truth)
    with pytest.raises(ValueError, match="must be eligible"):
        random_transition_mask(windows, truth, ~truth, seed=0)


def test_prepared_windows_are_reused_for_the_same_files(tmp_path, generated_comad):
    clear_prepared_cache()
    cfg = recipe_config("finetuned", tasks=("handover",), **FAST)
    first = prepare_data(cfg, generated_comad)
    again = prepare_data(dataclasses.replace(cfg, transitions="random"), generated_comad)
    assert again.train is first.train  # read and windowed once
    assert again.fingerprint != first.fingerprint  # the masks differ
    strided = prepare_data(dataclasses.replace(cfg, val_stride=5), generated_comad)
    assert len(strided.train) == len(first.train) and 0 < len(strided.val) < len(first.val) / 4
    clear_prepared_cache()
    assert prepare_data(cfg, generated_comad).fingerprint == first.fingerprint


def test_residual_variant_is_recorded_and_inherited(tmp_path):
    offsets = dataclasses.replace(TINY_MODEL, predict_offsets=True)
    cfg = recipe_config("base", epochs=1, steps_per_epoch=2, **{**FAST, "model": offsets})
    base = train(cfg, corpus_episodes(), tmp_path / "b")
    meta = read_metadata(base.best_checkpoint)
    assert meta.extra["predict_offsets"] is True and meta.model_config["predict_offsets"] is True
    assert meta.extra["deviations"]["model.predict_offsets"] == [True, False]
    ft = train(
        recipe_config("manicast", epochs=1, steps_per_epoch=2, **FAST),
        comad_episodes(),
        tmp_path / "f",
        init=base.best_checkpoint,
    )
    ft_meta = read_metadata(ft.best_checkpoint)
    assert ft_meta.extra["predict_offsets"] is True  # the fine-tune inherits the base's architecture
    assert ft_meta.extra["deviations"]["model.predict_offsets"] == [True, False]


def test_tasks_select_the_episodes(tmp_path):
    episodes = comad_episodes("handover") + comad_episodes("table_setting", first_seed=10)
    cfg = recipe_config("scratch", epochs=1, steps_per_epoch=1, tasks=("table_setting",), **FAST)
    result = train(cfg, episodes, tmp_path / "t")
    config = json.loads((result.out_dir / "config.json").read_text())
    assert config["data"]["tasks"] == ["table_setting"] and config["data"]["episodes"]["train"] == 3
    cfg = dataclasses.replace(cfg, tasks=("stirring",))
    with pytest.raises(ValueError, match=r"tasks: expected episodes of \['reactive_stirring'\]"):
        train(cfg, episodes, tmp_path / "u")


def test_transition_recipes_need_transition_windows(tmp_path):
    episodes = comad_episodes(transitions=())
    cfg = dataclasses.replace(recipe_config("scratch", epochs=1, **FAST), transition_fraction=1.0)
    with pytest.raises(ValueError, match="samples transition windows .* but the training split has none"):
        train(cfg, episodes, tmp_path / "x")


def test_stirring_transitions_belong_to_the_reaching_person():
    episodes = comad_episodes("reactive_stirring", reaching_person="A")
    cfg = recipe_config("scratch", **FAST)
    data = prepare_data(cfg, episodes)
    assert data.train_transition.any()
    assert set(data.train.person[data.train_transition]) == {"A"}
    assert set(data.train.person[data.train.is_transition]) == {"A", "B"}  # the windowing marks both
    everyone = prepare_data(dataclasses.replace(cfg, stirring_reaching_only=False), episodes)
    assert set(everyone.train.person[everyone.train_transition]) == {"A", "B"}


def test_cost_defined_transitions_keep_delta_percent_per_task(tmp_path):
    episodes = comad_episodes("handover") + comad_episodes("table_setting", first_seed=10)
    cfg = recipe_config("manicast-t", transitions="cost", delta_percent=20.0, **FAST)
    data = prepare_data(cfg, episodes)
    for task in ("handover", "table_setting"):
        in_task = data.train.task == task
        share = data.train_transition[in_task].mean()
        assert 0.19 <= share <= 0.22, (task, share)
    assert (
        data.fingerprint
        != prepare_data(dataclasses.replace(cfg, transitions="annotated"), episodes).fingerprint
    )


def test_cost_transitions_on_stirring_rank_the_reaching_wrist_near_the_pot():
    episode = make_episode(3, task="reactive_stirring", persons=("A",), transitions=())
    windows = make_window_set([episode], WindowConfig(stride=5))
    wrists = windows.future_world()[:, :, list(WRIST_INDICES)]
    pot = tuple(float(v) for v in wrists[0, -1, 0])  # the pot where one window's wrist ends up
    cost = stirring_cmax(windows, pot, radius_m=0.05, softness_m=0.01)
    distance = np.linalg.norm(wrists[..., :2] - np.asarray(pot[:2]), axis=-1).min(axis=(1, 2))
    assert cost[0] > 0.99 and cost[distance > 0.15].max() < 1e-3
    order = np.argsort(distance, kind="stable")
    assert np.all(np.diff(cost[order]) <= 1e-12)  # closer never costs less
    config = TransitionCostConfig(pot_position_m=pot, delta_percent=10.0)
    mask = cost_transitions(windows, config)
    ranked = stirring_cmax(windows, pot, config.pot_radius_m, config.pot_softness_m)
    assert mask.mean() >= 0.1 and ranked[mask].min() > ranked[~mask].max()  # the top 10 % (ties kept)
    assert mask[np.argmin(distance)] and not mask[np.argmax(distance)]
    eligible = np.arange(len(windows)) % 2 == 0
    masked = cost_transitions(windows, TransitionCostConfig(pot_position_m=pot), eligible)
    assert not masked[~eligible].any() and masked.any()


def test_handover_and_table_setting_costs_known_answers():
    episode = make_episode(1, persons=("A",), transitions=())
    windows = make_window_set([episode], WindowConfig(stride=10))
    windows.history[:] = 0.0
    windows.future[:] = 0.0
    windows.future[0, 7, WRIST_INDICES[1]] = (0.3, 0.4, 0.0)  # 0.5 m away at one frame
    np.testing.assert_allclose(handover_cmax(windows)[:2], [0.5, 0.0])
    np.testing.assert_allclose(table_setting_cmax(windows)[:2], [0.5 * 25.0, 0.0])  # 0.5 m in 1/25 s


def test_measure_train_throughput_runs_the_training_step():
    torch.manual_seed(0)
    from manicast.forecast.stsgcn import STSGCN

    model = STSGCN(TINY_MODEL)
    before = [p.detach().clone() for p in model.parameters()]
    rate = measure_train_throughput(model, batch_size=32, steps=2, warmup=1, num_windows=128)
    assert math.isfinite(rate) and rate > 0
    assert any(not torch.equal(a, b) for a, b in zip(before, model.parameters(), strict=True))
    with pytest.raises(ValueError, match="steps and batch_size"):
        measure_train_throughput(model, steps=0)


def test_train_config_serialises_to_json():
    cfg = recipe_config("manicast", pot_position_m=(0.6, 0.0, 0.85))
    data = cfg.to_dict()
    json.dumps(data)
    again = TrainConfig(**{**data, "milestones": tuple(data["milestones"]), "tasks": tuple(data["tasks"])})
    assert again == cfg


# ----------------------------------------------------------------------------------------------
# Command line, on the project's generated CoMaD-format data


@pytest.fixture(scope="module")
def generated_comad(tmp_path_factory):
    """The quick generated dataset, cut to one train and one val episode of stirring and handover."""
    from manicast.data.comad import write_comad_directory
    from manicast.data.io import read_episodes
    from manicast.data.synth.generate import generate_dataset

    full = tmp_path_factory.mktemp("comad_full")
    generate_dataset(full, quick=True)
    keep, seen = [], set()
    for ep in read_episodes(full):
        key = (ep.task, ep.metadata.get("split"))
        if ep.task in ("reactive_stirring", "handover") and key[1] in ("train", "val") and key not in seen:
            seen.add(key)
            keep.append(ep)
    assert len(keep) == 4
    out = tmp_path_factory.mktemp("comad")
    write_comad_directory(keep, out)
    return out


def test_cli_trains_and_fine_tunes_on_generated_data(generated_comad, tmp_path, monkeypatch, capsys):
    from manicast.cli import main

    monkeypatch.chdir(tmp_path)
    quick = ["--epochs", "1", "--steps-per-epoch", "1", "--batch-size", "32", "--no-progress"]
    assert main(["train", "scratch", "--data", str(generated_comad), "--tasks", "handover", *quick]) == 0
    (run,) = (tmp_path / "runs" / "train-scratch").iterdir()  # the default run directory
    meta = read_metadata(run / "best.pt")
    assert meta.recipe == "scratch" and meta.tasks == ("handover",) and meta.data_path == str(generated_comad)
    assert "checkpoint:" in capsys.readouterr().out
    # Cost-defined stirring transitions (the generated scene's pot), wrist-weighted fine-tuning.
    args = ["--data", str(generated_comad), "--init", str(run / "best.pt"), "--tasks", "stirring"]
    out = tmp_path / "mw"
    assert main(["train", "manicast-w", *args, "--transitions", "cost", "--out", str(out), *quick]) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["train_config"]["transitions"] == "cost" and config["train_config"]["wrist_weight"] == 5.0
    assert 0 < config["data"]["train_transition_windows"] < config["data"]["train_windows"]
    # A checkpoint that does not fit the run is refused with one clear line.
    assert (
        main(["train", "finetuned", *args, "--heading", "canonical", "--out", str(tmp_path / "x"), *quick])
        == 1
    )
    err = capsys.readouterr().err
    assert "best.pt: heading: checkpoint does not fit: expected 'canonical', found 'none'" in err
