import numpy as np
import pytest

from manicast.data import Episode, PersonTrack, TransitionWindow
from manicast.data.windows import (
    TransitionMixtureSampler,
    WindowConfig,
    cost_transition_mask,
    make_window_set,
    make_windows,
    reaching_person_mask,
    resample_indices,
    resample_linear,
    split_episodes,
    to_local,
    to_world,
)
from manicast.skeleton import FORECAST_JOINTS, REQUIRED_JOINTS


def _episode(seconds=10.0, rate=120.0, seed=0, transitions=(), name="ep", yaw=0.0):
    rng = np.random.default_rng(seed)
    f = int(seconds * rate)
    base = np.array(
        [
            [0, 0, 0.5],
            [0, 0.2, 0.45],
            [0, -0.2, 0.45],
            [0, 0.25, 0.2],
            [0, -0.25, 0.2],
            [0.2, 0.25, 0.2],
            [0.2, -0.25, 0.2],
            [0, 0.1, 0.0],
        ],
        np.float32,
    )
    c, s = np.cos(yaw), np.sin(yaw)
    base = base @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], np.float32).T
    drift = np.cumsum(rng.normal(0, 0.002, (f, 1, 3)), axis=0).astype(np.float32)
    pos = base[None] + drift + np.array([1.0, 2.0, 1.0], np.float32)
    return Episode(
        persons={"A": PersonTrack.from_positions(pos)},
        joint_names=REQUIRED_JOINTS,
        rate_hz=rate,
        transitions=[TransitionWindow(*w) for w in transitions],
        task="handover",
        name=name,
    )


def test_resample_indices_true_25hz_like_release():
    idx = resample_indices(1200, 120, 25)
    assert idx.size == 250 and idx[0] == 0 and idx[-1] == 1199
    expected = np.round(np.linspace(0, 1199, 250)).astype(int)
    np.testing.assert_array_equal(idx, expected)
    # mean spacing is 4.8 source frames = 25 Hz, not 5 (= 24 Hz)
    assert abs(np.diff(idx).mean() - 1199 / 249) < 1e-9


def test_windows_shapes_waist_relative_and_invertible():
    ep = _episode()
    ws = make_windows(ep)
    n25 = resample_indices(ep.num_frames, 120, 25).size
    assert len(ws) == n25 - 35 + 1
    assert ws.history.shape == (len(ws), 10, 7, 3) and ws.future.shape == (len(ws), 25, 7, 3)
    # waist at the last observed frame is the origin: BackTop there sits 0.5 m above, 0.1 m to -y
    np.testing.assert_allclose(
        ws.history[:, -1, 0], np.array([0, -0.1, 0.5]) + 0 * ws.history[:, -1, 0], atol=1e-5
    )
    world = ws.future_world()
    pos, _ = ep.joints("A", FORECAST_JOINTS)
    idx = resample_indices(ep.num_frames, 120, 25)
    np.testing.assert_allclose(world[0], pos[idx[10:35]], atol=1e-5)
    np.testing.assert_allclose(ws.time_s[0], idx[9] / 120)


def test_canonical_heading_faces_plus_x_and_inverts():
    ep = _episode(yaw=1.1)
    ws = make_windows(ep, WindowConfig(heading="canonical"))
    last = ws.history[:, -1]
    shoulder = last[:, 1] - last[:, 2]  # left - right
    np.testing.assert_allclose(shoulder[:, 0], 0, atol=1e-5)
    assert (shoulder[:, 1] > 0).all()
    world = ws.future_world()
    plain = make_windows(ep)
    np.testing.assert_allclose(world, plain.future_world(), atol=1e-5)
    local, origin, rot = to_local(plain.history_world(), plain.origin, "canonical")
    np.testing.assert_allclose(to_world(local, origin, rot), plain.history_world(), atol=1e-5)


def test_missing_frame_between_resampled_frames_is_ignored_like_release():
    ep = _episode()
    idx = resample_indices(ep.num_frames, 120, 25)
    off_grid = next(f for f in range(600, 700) if f not in set(idx))
    ep.persons["A"].missing[off_grid, 5] = True
    ws = make_windows(ep)
    assert ws.dropped_missing == 0 and len(ws) == len(make_windows(_episode()))


def test_missing_frame_on_resampled_grid_drops_exactly_35_windows():
    ep = _episode()
    idx = resample_indices(ep.num_frames, 120, 25)
    ep.persons["A"].missing[idx[100], 7] = True  # the waist
    ws = make_windows(ep)
    assert ws.dropped_missing == 35


def test_transition_windows_follow_release_rule():
    ep = _episode(seconds=12, transitions=[(4.0, 8.0)])
    ws = make_windows(ep)
    starts = np.rint(ws.time_s * 25).astype(int) - 9  # approx start frame of each window
    tr = ws.is_transition
    assert tr.any() and not tr.all()
    # every transition window starts no earlier than 10 frames before 4 s and ends by 8 s
    assert starts[tr].min() >= 100 - 10 - 1
    assert (starts[tr] + 34).max() <= 200 + 1
    # count: starts from 90 to 200-34=166 inclusive
    assert tr.sum() == 166 - 90 + 1


def test_sampler_mixes_half_transitions_and_is_deterministic():
    mask = np.zeros(1000, bool)
    mask[:100] = True
    s = TransitionMixtureSampler(mask, batch_size=64, transition_fraction=0.5, seed=3)
    batches = list(s)
    assert len(batches) == 16
    frac = np.mean([mask[b].mean() for b in batches])
    assert 0.5 <= frac <= 0.6  # half forced + ~10% of the uniform half
    again = list(TransitionMixtureSampler(mask, batch_size=64, transition_fraction=0.5, seed=3))
    assert all((a == b).all() for a, b in zip(batches, again, strict=True))
    only = list(TransitionMixtureSampler(mask, batch_size=32, transition_fraction=1.0))
    assert all(mask[b].all() for b in only) and len(only) == 4
    ranks = [list(TransitionMixtureSampler(mask, 64, 0.5, seed=3, rank=r, world_size=2)) for r in (0, 1)]
    for b, r0, r1 in zip(batches, *ranks, strict=True):
        np.testing.assert_array_equal(np.sort(np.concatenate([r0, r1])), np.sort(b))


def test_sampler_rejects_bad_input():
    with pytest.raises(ValueError, match="no transition windows"):
        TransitionMixtureSampler(np.zeros(5, bool), 4, 0.5)
    with pytest.raises(ValueError, match="transition_fraction"):
        TransitionMixtureSampler(np.ones(5, bool), 4, 1.5)


def test_cost_transition_mask_top_delta_percent():
    ws = make_windows(_episode())
    cost = np.linspace(0, 1, len(ws))
    mask = cost_transition_mask(ws, lambda w: cost, delta_percent=10)
    assert abs(mask.mean() - 0.10) < 0.01
    assert cost[mask].min() >= cost[~mask].max()
    with pytest.raises(ValueError, match="non-finite"):
        cost_transition_mask(ws, lambda w: np.full(len(w), np.nan))


def test_window_set_concat_and_split():
    eps = [_episode(seed=i, name=f"ep{i}") for i in range(10)]
    ws = make_window_set(eps[:3])
    assert ws.episode_names == ["ep0", "ep1", "ep2"] and set(ws.episode) == {0, 1, 2}
    splits = split_episodes(eps, seed=1)
    assert [len(splits[k]) for k in ("train", "val", "test")] == [8, 1, 1]
    assert split_episodes(eps, seed=1)["test"][0].name == splits["test"][0].name
    eps[0].metadata["split"] = "test"
    assert eps[0] in split_episodes(eps, seed=1)["test"]


def _ramp(rate: float, seconds: float = 3.0, speed: float = 0.5) -> Episode:
    """Every joint moving along +x at ``speed`` m/s, recorded at ``rate`` Hz (a 30 fps BVH's case)."""
    f = int(seconds * rate)
    t = np.arange(f) / rate
    pos = _episode(seconds=seconds, rate=rate).persons["A"].positions[:1].repeat(f, axis=0)
    pos[..., 0] += (speed * t)[:, None].astype(np.float32)
    return Episode(persons={"A": PersonTrack.from_positions(pos)}, joint_names=REQUIRED_JOINTS, rate_hz=rate)


def test_linear_resampling_puts_30_fps_frames_at_exact_40_ms_steps():
    ep = _ramp(30.0)
    nearest = make_windows(ep, WindowConfig(stride=1))
    linear = make_windows(ep, WindowConfig(stride=1, resample="linear"))
    # the history's steps along x, in m: 0.5 m/s x 40 ms = 20 mm each with "linear"
    steps_nearest = np.diff(nearest.history[:, :, 0, 0], axis=1)
    steps_linear = np.diff(linear.history[:, :, 0, 0], axis=1)
    np.testing.assert_allclose(steps_linear, 0.02, atol=2e-6)
    # the release's nearest frames step one or two 33 ms frames: 16.7 or 33.3 mm
    assert (
        np.isclose(steps_nearest, 0.5 / 30, atol=2e-6).any()
        and np.isclose(steps_nearest, 1 / 30, atol=2e-6).any()
    )
    np.testing.assert_allclose(linear.time_s, (np.arange(len(linear)) + 9) / 25.0)
    np.testing.assert_allclose(linear.future[:, -1, 0, 0], 0.5 * 25 / 25.0, atol=2e-6)  # 1 s ahead: 0.5 m


def test_linear_resampling_marks_what_it_interpolates_from_a_missing_frame():
    positions = np.arange(13, dtype=np.float32)[:, None, None].repeat(3, axis=2)  # (13, 1, 3)
    missing = np.zeros((13, 1), bool)
    missing[7] = True
    positions[7] = np.nan  # what a reader may leave in a missing joint
    out, gone, times = resample_linear(positions, missing, 30.0, 25.0)
    # model frames at 0, 40, 80, ... ms = source frames 0, 1.2, 2.4, 3.6, 4.8, 6.0, 7.2, 8.4, 9.6, 10.8, 12.0
    assert out.shape == (11, 1, 3) and np.allclose(times, np.arange(11) / 25.0)
    assert gone[:, 0].tolist() == [False] * 5 + [False, True] + [False] * 4  # 6.0 is frame 6 alone
    np.testing.assert_allclose(out[~gone[:, 0], 0, 0], (np.arange(11) * 1.2)[~gone[:, 0]], atol=1e-5)
    assert np.isfinite(out[~gone[:, 0]]).all()
    # 120 Hz -> 25 Hz: every fifth model frame falls on a source frame and copies it
    idx_out, _, _ = resample_linear(
        np.arange(121, dtype=np.float32)[:, None, None], np.zeros((121, 1), bool), 120.0, 25.0
    )
    assert idx_out[5, 0, 0] == 24.0 and np.isclose(idx_out[1, 0, 0], 4.8)


def test_config_validation():
    with pytest.raises(ValueError, match="resample"):
        WindowConfig(resample="cubic")
    with pytest.raises(ValueError, match="heading"):
        WindowConfig(heading="north")
    with pytest.raises(ValueError, match="history"):
        WindowConfig(history=0)


def test_reaching_person_mask_keeps_only_the_stirring_reacher():
    ep = _episode(transitions=[(2.0, 6.0)])
    ep.persons["B"] = PersonTrack.from_positions(ep.persons["A"].positions + 1.0)
    ep.task, ep.reaching_person = "reactive_stirring", "B"
    ws = make_windows(ep)
    mask = reaching_person_mask(ws, [ep])
    np.testing.assert_array_equal(mask, ws.person == "B")
    ep.task = "handover"  # other tasks keep both persons
    assert reaching_person_mask(ws, [ep]).all()
