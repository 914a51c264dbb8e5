"""Planning metrics on hand-made signals whose answers are known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from manicast.tasks.handover.metrics import (
    HandoverEvent,
    detection_time,
    exchange_from_hands,
    exchange_from_object,
    handover_metrics,
    path_until_goal,
)
from manicast.tasks.metrics.common import Rate, intervals, rising_edges, summarize
from manicast.tasks.metrics.offline import (
    matched_gains,
    offline_goal_detection,
    offline_stirring,
    threshold_switches,
)
from manicast.tasks.stirring.metrics import (
    StirEvent,
    distance_to_circle,
    event_timing,
    false_detections,
    motion_rest_signal,
    reference_events,
    stirring_metrics,
)
from manicast.tasks.table_setting.metrics import contact_stats, table_setting_metrics

DT = 0.02  # MPC step
T = np.round(np.arange(0, 20.0, DT), 10)  # 20 s at 50 Hz


def box(*spans: tuple[float, float]) -> np.ndarray:
    """Rest signal that is True on [a, b) for each span."""
    m = np.zeros(T.shape, dtype=bool)
    for a, b in spans:
        m |= (T >= a - 1e-9) & (T < b - 1e-9)
    return m


# ----------------------------------------------------------------------------- common
def test_summary_mean_and_standard_error():
    s = summarize([1.0, 2.0, 3.0, None], "ms")
    assert s.mean == pytest.approx(2.0)
    assert s.stderr == pytest.approx(1.0 / math.sqrt(3))  # std(ddof=1) = 1
    assert (s.n, s.missing) == (3, 1)
    assert summarize([5.0]).stderr == 0.0
    assert summarize([None]).mean is None


def test_summary_rejects_nan():
    with pytest.raises(ValueError, match="must be None"):
        summarize([1.0, float("nan")])


def test_rate_and_edges():
    assert Rate(1, 4).value == 0.25 and Rate(0, 0).value is None
    with pytest.raises(ValueError):
        Rate(3, 2)
    m = box((1.0, 2.0), (5.0, 6.0))
    assert list(rising_edges(T, m)) == pytest.approx([1.0, 5.0])
    assert intervals(T, m) == [
        (pytest.approx(1.0), pytest.approx(2.0)),
        (pytest.approx(5.0), pytest.approx(6.0)),
    ]
    assert intervals(T, box((19.0, 30.0)))[0][1] is None


# ----------------------------------------------------------------------------- stirring
REF = box((5.0, 8.0), (12.0, 14.0))  # CUR: two reaches


def test_reference_events():
    ev = reference_events(T, REF)
    assert [(e.stop_s, e.restart_s) for e in ev] == [
        (pytest.approx(5.0), pytest.approx(8.0)),
        (pytest.approx(12.0), pytest.approx(14.0)),
    ]


def test_cur_against_itself_is_zero():
    m = stirring_metrics([(T, REF, reference_events(T, REF))])
    assert m.stop_time.mean == pytest.approx(0.0)
    assert m.restart_time.mean == pytest.approx(0.0)
    assert m.fdr == 0.0


def test_model_earlier_by_known_amounts():
    # 300 ms earlier stop, 500 ms earlier restart on the first reach; 200 ms late stop on the second,
    # 100 ms late restart.
    model = box((4.7, 7.5), (12.2, 14.1))
    m = stirring_metrics([(T, model, reference_events(T, REF))])
    stops = [r.stop_gain_ms for r in m.events]
    restarts = [r.restart_gain_ms for r in m.events]
    assert stops == pytest.approx([300.0, -200.0])
    assert restarts == pytest.approx([500.0, -100.0])
    assert m.stop_time.mean == pytest.approx(50.0)
    assert m.stop_time.stderr == pytest.approx(250.0)  # two values 300, -200: std 353.55/sqrt2
    assert m.fdr == 0.0


def test_future_oracle_is_capped_at_horizon():
    # An oracle shifted by exactly the horizon: gains of 1000 ms.
    fut = box((4.0, 7.0), (11.0, 13.0))
    m = stirring_metrics([(T, fut, reference_events(T, REF))], horizon_s=1.0)
    assert m.stop_time.values == pytest.approx((1000.0, 1000.0))
    assert m.restart_time.values == pytest.approx((1000.0, 1000.0))
    assert m.fdr == 0.0


def test_worst_case_always_at_rest():
    worst = np.ones_like(REF)
    m = stirring_metrics([(T, worst, reference_events(T, REF))])
    assert m.stop_time.values == pytest.approx((1000.0, 1000.0))  # capped
    assert m.restart_time.n == 0 and m.restart_time.missing == 2  # never resumes
    assert (m.false_detections.hits, m.false_detections.total) == (1, 1)  # the switch at t = 0


def test_missed_reach_and_false_detection():
    model = box((2.0, 2.5), (11.8, 14.0))  # a spurious rest at 2 s; misses the first reach
    ev = reference_events(T, REF)
    res = [event_timing(T, model, e) for e in ev]
    assert res[0].stop_gain_ms is None and res[0].restart_gain_ms is None
    assert res[1].stop_gain_ms == pytest.approx(200.0)
    rate = false_detections(T, model, ev, horizon_s=1.0, tolerance_s=0.1)
    assert (rate.hits, rate.total) == (1, 2)
    m = stirring_metrics([(T, model, ev)])
    assert m.stop_time.missing == 1 and m.fdr == pytest.approx(0.5)


def test_fdr_window_edges():
    ev = [StirEvent(5.0, 8.0)]
    # 1.1 s before the reach: inside horizon + tolerance; 1.2 s: outside.
    assert false_detections(T, box((3.9, 8.0)), ev).hits == 0
    assert false_detections(T, box((3.8, 8.0)), ev).hits == 1
    # Re-detection during the reach after a flicker is not false.
    assert false_detections(T, box((4.8, 6.0), (6.5, 8.0)), ev).hits == 0


def test_restart_uses_final_resume_and_flicker():
    ev = StirEvent(5.0, 8.0)
    r = event_timing(T, box((4.9, 6.0), (6.4, 7.6)), ev)
    assert r.stop_gain_ms == pytest.approx(100.0)
    assert r.restart_gain_ms == pytest.approx(400.0)


def test_motion_signal_on_circle():
    center, radius = np.array([0.5, 0.0, 0.9]), 0.05
    angles = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    on = np.stack(
        [center[0] + radius * np.cos(angles), center[1] + radius * np.sin(angles), np.full(8, center[2])],
        axis=1,
    )
    assert distance_to_circle(on, center, radius) == pytest.approx(np.zeros(8), abs=1e-12)
    off = on + np.array([0.0, 0.0, 0.04])
    assert distance_to_circle(off, center, radius) == pytest.approx(np.full(8, 0.04))
    assert not motion_rest_signal(on, center, radius).any()
    assert motion_rest_signal(off, center, radius, off_circle_m=0.03).all()
    centre_point = center[None]
    assert distance_to_circle(centre_point, center, radius)[0] == pytest.approx(radius)


# ----------------------------------------------------------------------------- handover
def _handover_scene():
    """Giver's right wrist moves from (0,0,1) to the goal (0.5,0,1) over 2..4 s and dwells."""
    t = np.round(np.arange(0, 8.0, 1 / 120), 10)
    s = np.clip((t - 2.0) / 2.0, 0, 1)
    right = np.stack([0.5 * s, np.zeros_like(t), np.ones_like(t)], axis=1)
    left = right + np.array([0.0, 0.4, -0.3])
    giver = np.stack([left, right], axis=1)
    # Taker's left hand comes to (0.55, 0, 1) at 5 s, then leaves.
    approach = 0.05 + 0.5 * np.abs(t - 5.0)
    taker_left = np.stack([0.5 + approach, np.zeros_like(t), np.ones_like(t)], axis=1)
    taker = np.stack([taker_left, taker_left + np.array([0.0, -0.5, 0.0])], axis=1)
    return t, giver, taker


def test_exchange_from_hands_and_object():
    t, giver, taker = _handover_scene()
    ev = exchange_from_hands(t, giver, taker, 1.0, 7.0)
    assert ev.exchange_s == pytest.approx(5.0, abs=1 / 120)
    assert ev.wrist == 1
    assert ev.location == pytest.approx((0.5, 0.0, 1.0), abs=1e-6)
    baton = giver[:, 1] + np.array([0.02, 0.0, 0.0])
    ev2 = exchange_from_object(t, baton, giver, taker, 1.0, 7.0)
    assert ev2.exchange_s == pytest.approx(5.0, abs=1 / 120)
    assert ev2.location == pytest.approx(ev.location, abs=1e-6)


def test_detection_times_of_current_and_oracle():
    t, giver, taker = _handover_scene()
    ev = HandoverEvent(1.0, 5.0, (0.5, 0.0, 1.0), 1)
    cur = giver[:, 1]
    # CUR: the wrist is within 10 cm when 0.5 * s > 0.4, i.e. s > 0.8, t > 3.6 s.
    t_cur = detection_time(t, cur, ev, 0.10)
    assert t_cur == pytest.approx(3.6, abs=1 / 120 + 1e-9)
    # An oracle seeing 1 s ahead detects 1 s earlier.
    idx = np.minimum(np.arange(t.size) + 120, t.size - 1)
    t_fut = detection_time(t, cur[idx], ev, 0.10)
    assert t_fut == pytest.approx(2.6, abs=1 / 120 + 1e-9)
    # A forecast that touches the goal for 0.2 s, then leaves, has detected only once it stays 0.3 s.
    bad = cur.copy()
    bad[(t > 2.0) & (t < 2.2)] = (0.5, 0.0, 1.0)
    assert detection_time(t, bad, ev, 0.10) == pytest.approx(t_cur)
    assert detection_time(t, bad, ev, 0.10, hold_s=None) == pytest.approx(2.0 + 1 / 120, abs=1e-6)
    held = cur.copy()
    held[(t > 2.0) & (t < 2.4)] = (0.5, 0.0, 1.0)
    assert detection_time(t, held, ev, 0.10) == pytest.approx(2.0 + 1 / 120, abs=1e-6)
    # Near the exchange the hold is cut there: a forecast arriving 0.1 s before it counts.
    late = np.where((t >= 4.9)[:, None], cur, cur + 1.0)
    assert detection_time(t, late, ev, 0.10) == pytest.approx(4.9, abs=1 / 120)
    # A forecast that is never near: missed.
    assert detection_time(t, cur + 1.0, ev, 0.10) is None


def test_path_until_goal_straight_line():
    t = np.round(np.arange(0, 3.0, DT), 10)
    x = np.clip(t - 1.0, 0.0, 1.0) * 0.4  # 0.4 m along x between 1 s and 2 s
    ee = np.stack([x, np.zeros_like(t), np.zeros_like(t)], axis=1)
    length, time = path_until_goal(t, ee, np.array([0.4, 0.0, 0.0]), start_s=0.5, tolerance_m=0.02)
    # Within 2 cm when x > 0.38: t > 1.95 s; first sample 1.96 s.
    assert time == pytest.approx(1.96 - 0.5)
    assert length == pytest.approx(0.4 * 0.96)
    assert path_until_goal(t, ee, np.array([5.0, 0.0, 0.0]), 0.5) == (None, None)


def test_handover_metrics_pooling():
    m = handover_metrics([2.0, None, 3.0], [2.5, 3.0, 3.0], [(0.3, 2.0), (0.9, 9.0), (None, None)])
    assert m.detection_gain.values == pytest.approx((500.0, 0.0))
    assert (m.correct_goal.hits, m.correct_goal.total) == (2, 3)
    assert m.path_length.values == pytest.approx((300.0,)) and m.path_length.missing == 1
    assert m.time_to_goal.values == pytest.approx((2.0,))


# ----------------------------------------------------------------------------- table setting
def test_contact_stats_known_answer():
    t = np.round(np.arange(0, 2.0, DT), 10)  # 100 steps
    d = np.full(t.shape, 0.2)
    d[10:15] = 0.04  # 5 steps = 0.1 s
    d[50:60] = 0.01  # 10 steps = 0.2 s
    d[55] = -0.01
    s = contact_stats(t, d, 0.05)
    assert s.min_distance_m == pytest.approx(-0.01)
    assert s.time_below_s == pytest.approx(0.3)
    assert s.contacts == 2
    m = table_setting_metrics([s, s], [10.0, None], [(3, 3), (2, 3)])
    assert m.min_distance.mean == pytest.approx(-10.0)
    assert m.completion_time.values == (10.0,) and m.completion_time.missing == 1
    assert m.goals_reached.mean == pytest.approx(100 * 5 / 6)


# ----------------------------------------------------------------------------- offline (release)
def test_offline_threshold_switches_are_strict():
    t = np.arange(6) / 24.0
    x = np.array([0.3, 0.4, 0.45, 0.4, 0.35, 0.5])
    stops, starts = threshold_switches(t, x, 0.4)
    assert stops == pytest.approx([t[2], t[5]])
    assert starts == pytest.approx([t[4]])


def test_offline_matching_window_is_open():
    assert matched_gains([5.0, 9.0], [4.5, 7.9, 8.5]) == pytest.approx([0.5, 0.5])
    assert matched_gains([5.0], [4.0]) == [None]  # exactly 1 s earlier is outside (strict)
    assert matched_gains([5.0], [5.0]) == [None]


def test_offline_stirring_known_gains():
    t = np.arange(0, 20 * 24) / 24.0
    current = np.where((t >= 5.0) & (t < 8.0), 0.6, 0.2)
    forecast = np.where((t >= 4.5) & (t < 7.25), 0.6, 0.2)
    res = offline_stirring([(t, current, forecast)])
    assert res.stop_time.values == pytest.approx((500.0,))
    assert res.restart_time.values == pytest.approx((750.0,))


def test_offline_goal_detection_known_gain():
    n = 240
    s = np.clip(np.arange(n) / 120.0, 0, 1)  # wrist reaches the goal at frame 120
    cur = np.stack([0.5 * s, np.zeros(n), np.zeros(n)], axis=1)
    fut = cur[np.minimum(np.arange(n) + 60, n - 1)]  # half a second ahead
    gain = offline_goal_detection(cur, fut, 120.0, 0.10)
    assert gain == pytest.approx(500.0, abs=1000 / 120 + 1e-6)
    assert offline_goal_detection(cur, cur + 1.0) is None
