"""The live planner sized to the MPC period at start (issue 22 part 2).

The choice is a pure function of measured step times (:func:`size_planner`), tested here with
injected times; one real short sizing through ``manicast run`` checks only the structure (the
choice is a rung of the ladder, the run plans at it, ``live.json`` records it), never a time.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from manicast.cli import build_parser, main
from manicast.cli.run import live_config
from manicast.data.comad import write_comad_episode
from manicast.data.synth.generate import generate_episode, participants
from manicast.runtime.session import RunSpec, close_run, open_run
from manicast.runtime.sizing import (
    DEFAULT_LADDER,
    SizingConfig,
    exceedances_allowed,
    p99_ms,
    parse_rung,
    size_planner,
)

PERIOD_S = 0.02  # 50 Hz
SIZES = [parse_rung(r) for r in DEFAULT_LADDER]


def _times(p99_target_ms: float, n: int = 100) -> list[float]:
    """``n`` step times (s) whose p99 is exactly ``p99_target_ms``: all equal to it."""
    return [p99_target_ms / 1000.0] * n


def _measure(table: dict[tuple[int, int], list[float]], calls: list[tuple[int, int]]):
    def measure(k: int, h: int) -> list[float]:
        calls.append((k, h))
        return table[(k, h)]

    return measure


def test_the_largest_size_whose_p99_leaves_the_margin_is_chosen_and_smaller_ones_are_not_measured():
    # budget: 70 % of 20 ms = 14 ms. 500x30 and 350x30 take longer, 250x30 fits exactly.
    table = {s: _times(t) for s, t in zip(SIZES, [19.0, 14.5, 14.0, 9.0, 6.0, 2.0], strict=True)}
    calls: list[tuple[int, int]] = []
    result = size_planner(SIZES, _measure(table, calls), PERIOD_S, 0.3)
    assert (result.particles, result.horizon) == (250, 30) and result.fits
    assert calls == SIZES[:3]  # measured largest first, stopped at the first that fits
    assert result.budget_ms == pytest.approx(14.0)
    assert [t.fits for t in result.timings] == [False, False, True]
    summary = result.summary()
    assert summary["particles"] == 250 and summary["ladder"] == list(DEFAULT_LADDER)
    assert [m["size"] for m in summary["measured"]] == ["500x30", "350x30", "250x30"]
    assert "250x30" in summary["reason"] and "14.0 ms" in summary["reason"]
    json.dumps(summary)  # JSON-ready


def test_the_paper_size_is_chosen_when_it_fits_and_a_larger_margin_moves_the_choice_down():
    table = {s: _times(t) for s, t in zip(SIZES, [11.0, 8.0, 6.0, 4.0, 3.0, 1.0], strict=True)}
    assert size_planner(SIZES, _measure(table, []), PERIOD_S, 0.3).size == "500x30"
    # margin 0.5: budget 10 ms
    assert size_planner(SIZES, _measure(table, []), PERIOD_S, 0.5).size == "350x30"
    # a slower rate (25 Hz, 40 ms) leaves room for the paper's size even at margin 0.7 (12 ms)
    assert size_planner(SIZES, _measure(table, []), 0.04, 0.7).size == "500x30"


def test_one_slow_step_in_a_hundred_is_the_p99_tail_two_are_not():
    base = [0.005] * 100
    one = base[:99] + [0.030]
    two = base[:98] + [0.030, 0.030]
    assert exceedances_allowed(100) == 1
    table = {(500, 30): two, (350, 30): one, (48, 10): base}
    result = size_planner([(500, 30), (350, 30), (48, 10)], _measure(table, []), PERIOD_S, 0.3)
    # one 30 ms step lifts the interpolated p99 to 5 + 0.01 * 25 = 5.25 ms: fits
    assert result.size == "350x30" and result.timings[-1].p99_ms == pytest.approx(5.25)
    assert result.timings[0].p99_ms > 14.0 and result.timings[0].max_ms == pytest.approx(30.0)


def test_an_early_stop_decides_as_the_full_measurement_would():
    # Any prefix with more exceedances than the full count allows has its p99 over the budget too.
    rng = np.random.default_rng(0)
    for steps in (2, 10, 50, 100, 101, 300):
        allowed = exceedances_allowed(steps)
        for _ in range(50):
            n = int(rng.integers(allowed + 1, steps + 1))
            times = rng.uniform(0.0, 0.01, n)
            over = rng.choice(n, allowed + 1, replace=False)
            times[over] = 0.02
            assert p99_ms(times) > 10.0, (steps, n)


def test_when_nothing_fits_the_smallest_is_used_and_said_not_to_fit():
    table = {s: _times(30.0) for s in SIZES}
    result = size_planner(SIZES, _measure(table, []), PERIOD_S, 0.3)
    assert result.size == "48x10" and not result.fits and len(result.timings) == len(SIZES)
    assert "NO size" in result.describe()


def test_check_mode_keeps_the_given_size_and_says_when_it_does_not_fit():
    result = size_planner([(500, 30)], _measure({(500, 30): _times(18.0)}, []), PERIOD_S, 0.3, "check")
    assert result.size == "500x30" and not result.fits
    assert "as given" in result.describe() and "NOT fit" in result.describe()
    ok = size_planner([(32, 10)], _measure({(32, 10): _times(2.0)}, []), PERIOD_S, 0.3, "check")
    assert ok.fits and "fits" in ok.describe()


def test_bad_sizing_settings_are_refused_by_name():
    with pytest.raises(ValueError, match=r"SizingConfig\.ladder: planner size '500by30'"):
        SizingConfig(ladder=("500by30",))
    with pytest.raises(ValueError, match=r"SizingConfig\.mode"):
        SizingConfig(mode="auto")
    with pytest.raises(ValueError, match=r"SizingConfig\.margin"):
        SizingConfig(margin=1.0)
    with pytest.raises(ValueError, match="no step time"):
        size_planner([(5, 5)], lambda k, h: [], PERIOD_S, 0.3)


def _cli_config(*argv: str):
    return live_config(
        build_parser().parse_args(["run", "--source", "replay:x", "--task", "stirring", *argv]), None
    )


def test_the_cli_sizes_unless_the_user_gave_a_size_and_a_set_of_the_mode_wins():
    assert _cli_config().sizing.mode == "ladder"
    assert _cli_config("--particles", "500").sizing.mode == "check"
    assert _cli_config("--horizon", "20").sizing.mode == "check"
    assert _cli_config("--set", "mpc.mppi.num_particles=64").sizing.mode == "check"
    assert _cli_config("--set", "planner.mpc.mppi.horizon=12").sizing.mode == "check"
    assert _cli_config("--particles", "500", "--set", "sizing.mode=off").sizing.mode == "off"
    ladder = _cli_config("--set", "sizing.ladder=200x20,48x10").sizing
    assert ladder.sizes == ((200, 20), (48, 10)) and ladder.mode == "ladder"


@pytest.fixture(scope="module")
def stirring(tmp_path_factory):
    episode = generate_episode("reactive_stirring", 0, participants(0), 0, quick=True).episode
    return write_comad_episode(episode, tmp_path_factory.mktemp("sizing") / "stirring_0.json")


def test_a_real_short_sizing_picks_a_rung_of_the_ladder_and_the_run_plans_at_it(stirring):
    config = _cli_config("--set", "sizing.steps=20", "--set", "sizing.warmup_steps=3")
    assert config.sizing.mode == "ladder"
    run, _ = open_run(RunSpec(source=f"replay:{stirring}", live=config))
    try:
        sizing = run.sizing
        assert sizing is not None and sizing.mode == "ladder" and sizing.size in DEFAULT_LADDER
        measured = [t.size for t in sizing.timings]
        assert measured == list(DEFAULT_LADDER[: len(measured)]) and measured[-1] == sizing.size
        assert all(1 <= t.steps <= 20 for t in sizing.timings)
        assert all(t.fits == (t.p99_ms <= sizing.budget_ms + 1e-9) for t in sizing.timings)
        assert sizing.fits == sizing.timings[-1].fits
        assert sizing.budget_ms == pytest.approx(14.0) and sizing.period_ms == pytest.approx(20.0)
        size = (sizing.particles, sizing.horizon)
        mppi = run.loop.mpc.config.mppi  # the planner the run steps
        assert (mppi.num_particles, mppi.horizon) == size
        assert (run.config.planner.mpc.mppi.num_particles, run.config.planner.mpc.mppi.horizon) == size
        assert run.record.summary()["planner_sizing"] == {**sizing.summary(), "steps_down": []}
    finally:
        close_run(run)


def test_run_checks_a_given_size_says_so_and_records_it_in_live_json(stirring, tmp_path, capsys):
    out = tmp_path / "run"
    args = ["run", "--source", f"replay:{stirring}", "--task", "stirring", "--duration", "2"]
    sets = ["--particles", "32", "--horizon", "10", "--set", "settle_s=0", "--set", "sizing.steps=10"]
    assert main([*args, *sets, "--record", str(out)]) == 0
    said = capsys.readouterr().err
    sizing = json.loads((out / "live.json").read_text())["planner_sizing"]
    assert sizing["mode"] == "check" and (sizing["particles"], sizing["horizon"]) == (32, 10)
    assert [m["size"] for m in sizing["measured"]] == ["32x10"] and sizing["ladder"] == ["32x10"]
    assert sizing["reason"] in said and "(as given)" in said
    assert said.startswith("warning: ") != sizing["fits"]
    config = json.loads((out / "config.json").read_text())["live"]
    assert config["sizing"]["mode"] == "check" and config["planner"]["mpc"]["mppi"]["num_particles"] == 32


def test_the_probe_times_the_steps_beside_the_runs_forecaster(stirring):
    # The load: the run's forecaster on a streamed history at the stream's rate. What is checked
    # is the mechanism (it ran, never above its rate, on the history the run's buffer gives), not
    # a time.
    import time

    from manicast.forecast.baselines import ConstantVelocity
    from manicast.planner.bench import reaching_person_joints
    from manicast.runtime.live import LiveConfig, build_loop
    from manicast.runtime.session import load_episode
    from manicast.runtime.sizing import ProbeLoad, StepProbe, forecaster_load
    from manicast.tasks.registry import make_task

    config = LiveConfig()
    task, _ = make_task("stirring", load_episode(stirring))
    _, robot = build_loop(task, config.planner)
    probe = StepProbe(task, config, robot, budget_s=1.0, steps=30, warmup_steps=2)
    joints, waist = reaching_person_joints(probe.loop(48, 10).end_effector(probe.q0), 0.6)
    load = forecaster_load(ConstantVelocity(), config, joints[0], waist)
    assert load.rate_hz == config.stream_rate_hz and load.yield_s == config.forecast_yield_s
    _, forecast = load.work()  # the standing person, forecast as the run forecasts it
    assert forecast.shape == (25, 7, 3)
    np.testing.assert_allclose(forecast, np.repeat(joints[:1], 25, axis=0), atol=1e-6)

    started: list[float] = []

    def work() -> None:
        started.append(time.perf_counter())
        load.work()

    probe.load = ProbeLoad(work, 120.0, config.forecast_yield_s)
    start = time.perf_counter()
    times = probe(48, 10)
    wall = time.perf_counter() - start
    assert len(times) == 30 and probe.load_calls == len(started) > 0
    assert len(started) <= 120.0 * wall + 2  # never above its rate
    probe.load = None  # alone: nothing runs beside it
    probe(48, 10)
    assert probe.load_calls == len(started)


def test_a_load_unit_due_during_a_step_waits_for_its_end_up_to_its_yield():
    # Deterministic lower bounds only: a unit due while a step runs (idle cleared) starts no
    # earlier than its yield after it was due; once the step ends (idle set) units run again.
    import time

    from manicast.runtime.sizing import ProbeLoad, _LoadThread

    started: list[float] = []
    thread = _LoadThread(ProbeLoad(lambda: started.append(time.perf_counter()), 100.0, yield_s=0.2))
    thread.idle.clear()  # a step runs
    t0 = time.perf_counter()
    with thread:
        while not started:
            time.sleep(0.005)
        first = started[0] - t0
        thread.idle.set()  # the step ended
        while len(started) < 4:
            time.sleep(0.005)
    assert first >= 0.01 + 0.2 - 1e-3  # due after one period, then its whole yield
    assert thread.calls == len(started) >= 4


def test_a_step_down_is_due_when_the_runs_steps_no_longer_fit_the_budget_at_their_quantile():
    from manicast.runtime.sizing import should_step_down, smaller_rungs

    assert not should_step_down([True] * 99, 100, 0.9)  # not a full window yet
    assert not should_step_down([True] * 10 + [False] * 90, 100, 0.9)  # the p90's tail
    assert should_step_down([True] * 11 + [False] * 89, 100, 0.9)  # the p90 is over the budget
    assert should_step_down([True] * 2 + [False] * 98, 100, 0.99)  # the probe's p99 rule
    assert not should_step_down([True] * 20 + [False] * 100, 100, 0.9)  # only the last 100 count
    config = SizingConfig(mode="ladder")
    assert config.adapt and config.adapt_window == 100 and config.adapt_quantile == 0.9
    assert smaller_rungs(config, (500, 30)) == SIZES[1:]
    assert smaller_rungs(config, (48, 10)) == [] and smaller_rungs(config, (64, 12)) == []
    with pytest.raises(ValueError, match="adapt_window"):
        SizingConfig(adapt_window=1)
    with pytest.raises(ValueError, match="adapt_quantile"):
        SizingConfig(adapt_quantile=1.0)


def test_the_controller_continues_another_sizes_plan():
    import torch

    from manicast.planner.config import MPPIConfig
    from manicast.planner.mpc import ArmMPC, ArmMPCConfig

    def planner(k: int, h: int) -> ArmMPC:
        return ArmMPC(ArmMPCConfig(mppi=MPPIConfig(num_particles=k, horizon=h, seed=1)))

    big, small, longer = planner(64, 12), planner(32, 8), planner(32, 16)
    rng = torch.Generator().manual_seed(0)
    for name in ("mean_actions", "best_actions"):
        plan = getattr(big.controller, name)
        setattr(big.controller, name, (0.1 * torch.randn(plan.shape, generator=rng)).to(plan.dtype))
    big.controller.std = big.controller.std * 0.5
    big.controller.num_steps = 7
    big._steps_since_plan = 2
    small.continue_from(big)
    c, b = small.controller, big.controller
    assert torch.equal(c.mean_actions, b.mean_actions[:8].clamp(c.action_low, c.action_high))
    assert torch.equal(c.best_actions, b.best_actions[:8].clamp(c.action_low, c.action_high))
    assert torch.equal(c.std, b.std) and c.num_steps == 7 and small._steps_since_plan == 2
    longer.continue_from(big)  # a longer horizon: extended as a shift extends the plan
    held = longer.controller.mean_actions
    assert held.shape == (16, 7) and torch.equal(held[:12], b.mean_actions.clamp(c.action_low, c.action_high))
    tail = held[11:12] if longer.config.mppi.base_action == "repeat" else torch.zeros_like(held[11:12])
    assert torch.equal(held[12:], tail.expand(4, -1))


def test_a_run_sized_by_the_ladder_steps_down_when_its_deadlines_slip(stirring):
    # The sizing result is injected (150x25 fits, the larger sizes do not): no time is measured.
    config = _cli_config()
    table = {size: _times(30.0) for size in SIZES[:3]} | {size: _times(10.0) for size in SIZES[3:]}
    sizing = size_planner(SIZES, _measure(table, []), PERIOD_S, config.sizing.margin)
    run, _ = open_run(RunSpec(source=f"replay:{stirring}", live=config), sizing=sizing)
    try:
        chosen = (sizing.particles, sizing.horizon)
        assert chosen == (150, 25)
        rungs = SIZES[SIZES.index(chosen) + 1 :]
        assert [(k, h) for k, h, _ in run.fallbacks] == rungs == [(100, 20), (48, 10)]
        assert all(loop.task is run.loop.task for _, _, loop in run.fallbacks)
        before = run.loop
        window, budget_s = config.sizing.adapt_window, (1 - config.sizing.margin) * config.period_s
        fast, slow = 0.5 * budget_s, 1.5 * budget_s
        assert not any(run.adapt_size(slow if i < 10 else fast) for i in range(window))  # the p90's tail
        stepped = [run.adapt_size(slow) for _ in range(window)]
        # The window slides: the first 10 slow steps leave it as 10 new ones come in; the 11th
        # pushes out a fast one: 11 of the last 100 over the budget.
        assert stepped.index(True) == 10
        assert stepped.count(True) == 1  # then the window starts afresh (89 ticks: not full again)
        assert run.loop is not before and run.loop.task is before.task
        mppi = run.config.planner.mpc.mppi
        assert (
            (mppi.num_particles, mppi.horizon)
            == rungs[0]
            == (
                run.loop.mpc.config.mppi.num_particles,
                run.loop.mpc.config.mppi.horizon,
            )
        )
        (event,) = run.record.summary()["planner_sizing"]["steps_down"]
        assert event["from"] == f"{chosen[0]}x{chosen[1]}" and event["to"] == f"{rungs[0][0]}x{rungs[0][1]}"
        assert event["over_budget_in_window"] == 11 and event["window"] == window
        assert event["budget_ms"] == pytest.approx(1000 * budget_s)
        assert len(run.fallbacks) == len(rungs) - 1
    finally:
        close_run(run)
    given = _cli_config("--particles", "48", "--horizon", "10", "--set", "sizing.steps=5")
    run, _ = open_run(RunSpec(source=f"replay:{stirring}", live=given))
    try:
        assert run.fallbacks == []  # a size the user gave stays
    finally:
        close_run(run)


def test_a_threaded_run_steps_down_on_its_mpc_thread_and_keeps_planning(stirring):
    # A budget of 0.2 ms (margin 0.99): every step is over it, so the MPC thread steps down twice
    # within 3 s of wall clock; the run must go on planning with each smaller loop.
    from dataclasses import replace

    sets = ["--set", "sizing.adapt_window=40", "--set", "sizing.margin=0.99", "--set", "settle_s=0.2"]
    config = replace(_cli_config(*sets), duration_s=3.0)
    table = {size: _times(30.0) for size in SIZES[:3]} | {size: _times(10.0) for size in SIZES[3:]}
    sizing = size_planner(SIZES, _measure(table, []), PERIOD_S, 0.3)
    run, meta = open_run(RunSpec(source=f"replay:{stirring}", live=config), sizing=sizing)
    try:
        run.run()
    finally:
        close_run(run)
    downs = run.record.summary()["planner_sizing"]["steps_down"]
    assert [(d["from"], d["to"]) for d in downs] == [("150x25", "100x20"), ("100x20", "48x10")]
    assert downs[0]["tick"] >= 40 and downs[1]["tick"] >= downs[0]["tick"] + 40
    assert run.fallbacks == [] and run.loop.mpc.config.mppi.num_particles == 48
    rec = run.recording(meta)
    assert rec.num_steps > downs[1]["tick"]  # it planned on after the last step down
    assert np.isfinite(rec.q).all() and np.isfinite(rec.cost).all()
