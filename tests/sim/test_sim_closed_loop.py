"""Short closed-loop runs of each task on generated episodes: end to end, deterministic, recorded."""

from __future__ import annotations

import numpy as np
import pytest

from manicast.config_overrides import apply_values
from manicast.data.synth.generate import generate_episode, participants
from manicast.forecast.baselines import CurrentPose, WorstCase
from manicast.robot.config import JointLimits
from manicast.sim.evaluate import PlanEvalConfig, planning_table, run_planning, segments_for
from manicast.sim.forecasts import PlaybackFuture
from manicast.sim.recording import Recording
from manicast.sim.rollout import ClosedLoopConfig, run_episode
from manicast.tasks.registry import make_task

FAST = apply_values(
    ClosedLoopConfig(settle_s=0.2, threads=1), {"mpc.mppi.num_particles": 16, "mpc.mppi.horizon": 10}
)


@pytest.fixture(scope="module")
def episodes():
    people = participants(0)
    return {
        task: generate_episode(task, 3, people, 0, quick=True).episode
        for task in ("reactive_stirring", "handover", "table_setting")
    }


def _first_event_span(task: str, episode, before: float, after: float) -> tuple[float, float]:
    config = PlanEvalConfig(closed_loop=FAST, segments="events", pre_s=before, post_s=after)
    return segments_for(task, episode, config)[0]


def test_stirring_fut_switches_a_horizon_before_cur(episodes):
    ep = episodes["reactive_stirring"]
    task, roles = make_task("stirring", ep)
    start, end = _first_event_span("stirring", ep, 1.5, 0.5)
    config = ClosedLoopConfig(**{**FAST.__dict__, "start_s": start, "end_s": min(end, start + 3.0)})
    cur = run_episode(ep, roles.partner, task, CurrentPose(), config)
    fut = run_episode(ep, roles.partner, task, PlaybackFuture(), config)
    rest_cur, rest_fut = cur.mode_mask("rest"), fut.mode_mask("rest")
    assert rest_cur.any() and rest_fut.any()
    t_cur = cur.times[np.argmax(rest_cur)]
    t_fut = fut.times[np.argmax(rest_fut)]
    assert t_cur - t_fut == pytest.approx(1.0, abs=0.05)
    assert np.isfinite(cur.distance).all()
    assert cur.meta["task"] == "stirring" and cur.meta["partner"] == roles.partner


def test_closed_loop_is_deterministic_and_within_limits(episodes):
    ep = episodes["table_setting"]
    config = ClosedLoopConfig(**{**FAST.__dict__, "end_s": 1.0})
    runs = []
    for _ in range(2):
        task, roles = make_task("table_setting", ep, end_s=1.0)
        runs.append(run_episode(ep, roles.partner, task, CurrentPose(), config))
    a, b = runs
    assert np.array_equal(a.q, b.q) and np.array_equal(a.ee, b.ee)
    limits = JointLimits()
    assert (a.q >= np.asarray(limits.q_min) - 1e-9).all() and (a.q <= np.asarray(limits.q_max) + 1e-9).all()
    assert (np.abs(a.qd) <= np.asarray(limits.v_max) + 1e-9).all()
    assert a.num_steps == 51  # 0 .. 1 s at 50 Hz


def test_handover_reaches_for_the_forecast_wrist_and_round_trips(episodes, tmp_path):
    ep = episodes["handover"]
    task, roles = make_task("handover", ep)
    assert task.events, "the generated handover episode has a handover"
    ev = task.events[0]
    config = ClosedLoopConfig(**{**FAST.__dict__, "start_s": ev.start_s - 0.2, "end_s": ev.exchange_s})
    rec = run_episode(ep, roles.partner, task, PlaybackFuture(), config)
    reach = rec.mode_mask("reach")
    assert reach.any()
    grasp = task.scene.grasp_position(np.asarray(ev.location))
    # FUT's grasp target comes near the true grasp position while reaching (it looks 1 s ahead, and the
    # giver's wrist need not dwell a whole second at the exchange: in the real KTH handover it leaves
    # about 0.6 s after arriving).
    assert np.linalg.norm(rec.target[reach] - grasp, axis=-1).min() < 0.15
    path = rec.save(tmp_path / "run.npz")
    back = Recording.load(path)
    assert np.array_equal(back.q, rec.q) and back.meta["task_description"]["events"][0]["wrist"] == ev.wrist
    worst = run_episode(ep, roles.partner, task, WorstCase(), config)
    assert not worst.mode_mask("reach").any()


def test_planning_table_from_runs(episodes):
    ep = episodes["handover"]
    task, _ = make_task("handover", ep)
    ev = task.events[0]
    short = PlanEvalConfig(
        closed_loop=ClosedLoopConfig(
            **{**FAST.__dict__, "start_s": ev.start_s - 0.2, "end_s": ev.exchange_s + 0.2}
        ),
    )
    recs = run_planning([ep], "handover", {"cur": "cur", "fut": "fut", "worst": "worst"}, short)
    table = planning_table("handover", recs, short)
    assert table.models == ["cur", "fut", "worst"]
    assert table.row("goal_detection_ms").cells["cur"].mean == pytest.approx(0.0)
    assert table.row("goal_detection_ms").cells["worst"] is None
    assert table.row("correct_goal_rate").cells["worst"].value == 0.0
