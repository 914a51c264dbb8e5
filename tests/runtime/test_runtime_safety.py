"""The safety watchdog, driven with explicit times: braking within limits, faults, resuming, the guard."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from types import SimpleNamespace
from typing import TYPE_CHECKING

import numpy as np
import pytest

from manicast.robot.config import READY_POSE, FrankaConfig, JointLimits
from manicast.runtime.franka_motion import MotionProfileConfig
from manicast.runtime.interfaces import OBSERVATION_JOINTS, ArmCapabilities, ArmState, HumanObservation
from manicast.runtime.safety import (
    REACTIONS,
    BrakeProfile,
    CommandGuard,
    Fault,
    Reaction,
    SafetyConfig,
    SafetyState,
    SafetyWatchdog,
)

if TYPE_CHECKING:  # the NatNet test imports them once natnet is known to be installed
    from manicast.runtime.natnet_server import NatNetServer
    from manicast.runtime.natnet_source import NatNetHumanSource

LIMITS = JointLimits()
V_MAX, A_MAX, J_MAX = (np.asarray(x) for x in (LIMITS.v_max, LIMITS.a_max, LIMITS.j_max))
FRAME_S = 1.0 / 120.0
#: A standing upper body (metres, z up) in OBSERVATION_JOINTS order.
BODY = np.array(
    [
        [0.0, 0.0, 1.50],  # BackTop
        [0.18, 0.0, 1.45],  # LShoulderBack
        [-0.18, 0.0, 1.45],  # RShoulderBack
        [0.25, 0.05, 1.18],  # LElbowOut
        [-0.25, 0.05, 1.18],  # RElbowOut
        [0.28, 0.25, 1.05],  # LWristOut
        [-0.28, 0.25, 1.05],  # RWristOut
        [0.1, -0.1, 1.0],  # WaistLBack
    ]
)


def obs(k: int, joints: np.ndarray | None = None, missing: np.ndarray | None = None) -> HumanObservation:
    """Frame ``k`` of a body walking along x at 0.5 m/s."""
    if joints is None:
        joints = BODY + np.array([0.5 * k * FRAME_S, 0.0, 0.0])
    if missing is None:
        missing = np.zeros(len(OBSERVATION_JOINTS), bool)
    return HumanObservation(k * FRAME_S, k, joints.astype(np.float32), missing)


def assert_within_limits(q: np.ndarray, h: float, rtol: float = 1e-6) -> None:
    """Finite differences of a command sequence ``(N, D)`` sampled every ``h`` s are within the FR3 limits."""
    assert np.isfinite(q).all()
    assert (q >= np.asarray(LIMITS.q_min)).all() and (q <= np.asarray(LIMITS.q_max)).all()
    v = np.diff(q, axis=0) / h
    a = np.diff(v, axis=0) / h
    j = np.diff(a, axis=0) / h
    assert (np.abs(v) <= V_MAX * (1 + rtol)).all(), np.abs(v).max(axis=0)
    assert (np.abs(a) <= A_MAX * (1 + rtol)).all(), np.abs(a).max(axis=0)
    assert (np.abs(j) <= J_MAX * (1 + rtol)).all(), np.abs(j).max(axis=0)


def brake_samples(profile: BrakeProfile, h: float = 1e-3, extra_s: float = 0.05) -> np.ndarray:
    times = profile.t0 + np.arange(0.0, profile.duration_s + extra_s, h)
    return np.stack([profile.sample(t)[0] for t in times])


@pytest.mark.parametrize(
    ("v0", "a0"),
    [
        (V_MAX, np.zeros(7)),  # full speed
        (V_MAX * 0.999, A_MAX),  # full speed and still accelerating
        (-0.5 * V_MAX, A_MAX),  # accelerating against the motion
        (np.full(7, 0.004), -A_MAX),  # slow and already braking hard: overshoots, then stops
        (np.zeros(7), np.zeros(7)),  # at rest
        (np.zeros(7), 0.5 * A_MAX),  # at rest, accelerating
    ],
)
def test_brake_profile_stops_within_the_limits(v0, a0):
    q0 = np.asarray(READY_POSE)
    profile = BrakeProfile(0.0, q0, v0, a0, LIMITS)
    q = brake_samples(profile)
    assert_within_limits(q, 1e-3)
    end = profile.sample(profile.duration_s)
    np.testing.assert_allclose(end[1], 0.0, atol=1e-9)  # zero velocity ...
    np.testing.assert_allclose(end[2], 0.0, atol=1e-9)  # ... and acceleration at the end
    np.testing.assert_array_equal(q[-1], q[-2])  # then holds
    # As fast as the limits allow: about v / a_max plus the jerk ramps.
    assert profile.duration_s <= np.max(np.abs(v0) / A_MAX) + 3 * A_MAX[0] / J_MAX[0] + 1e-9


def test_brake_profile_with_random_states():
    rng = np.random.default_rng(0)
    for _ in range(20):
        v0 = rng.uniform(-1, 1, 7) * V_MAX
        a0 = rng.uniform(-1, 1, 7) * A_MAX
        profile = BrakeProfile(1.5, np.asarray(READY_POSE), v0, a0, LIMITS)
        assert_within_limits(brake_samples(profile, h=2e-3), 2e-3)
        np.testing.assert_allclose(profile.sample(1.5 + profile.duration_s)[1], 0.0, atol=1e-9)


def test_brake_profile_holds_exactly_from_its_end_at_a_large_clock():
    # A monotonic clock hours past boot: now - t0 loses ~1e-11 s, and at exactly t0 + duration_s
    # the phases used to leave v ~ 1e-17 rad/s (CI once caught it in the NatNet stream-kill test).
    rng = np.random.default_rng(3)
    for _ in range(300):
        t0 = float(rng.uniform(0.0, 4e4))
        v0 = rng.uniform(-1, 1, 7) * V_MAX
        a0 = rng.uniform(-1, 1, 7) * A_MAX
        profile = BrakeProfile(t0, np.asarray(READY_POSE), v0, a0, LIMITS)
        _, v, a = profile.sample(t0 + profile.duration_s)
        assert np.all(v == 0.0) and np.all(a == 0.0), (t0, v, a)
        _, v_mid, _ = profile.sample(t0 + 0.5 * profile.duration_s)
        assert np.any(v_mid != 0.0)  # still braking half-way


def test_guard_never_passes_an_out_of_limit_command():
    guard = CommandGuard(LIMITS, 0.02)
    guard.reset(np.asarray(READY_POSE))
    rng = np.random.default_rng(1)
    sent = [guard.q.copy()]
    for _ in range(300):
        target, clipped = guard.limit(rng.uniform(-10, 10, 7))  # far outside every limit
        assert clipped
        sent.append(target)
    sent = np.stack(sent)
    assert_within_limits(sent, 0.02, rtol=1e-9)


def test_guard_passes_a_within_limit_command_unchanged():
    guard = CommandGuard(LIMITS, 0.02)
    q0 = np.asarray(READY_POSE)
    guard.reset(q0)
    t = np.arange(1, 200) * 0.02
    for tk in t:
        target = q0 + 0.2 * (1 - np.cos(2.0 * tk))  # 0.4 rad/s, 0.8 rad/s^2 at most
        out, clipped = guard.limit(target)
        assert not clipped and out is target


def test_guard_keeps_a_joint_able_to_stop_before_its_limit():
    guard = CommandGuard(LIMITS, 0.02)
    q0 = np.asarray(READY_POSE)
    guard.reset(q0)
    goal = q0.copy()
    goal[0] = 10.0  # far beyond q_max[0] = 2.7437
    for _ in range(100):
        guard.limit(goal)
        profile = BrakeProfile(0.0, guard.q, guard.v, guard.a, LIMITS)
        # A stop from any commanded state never needs the position clamp (it would break the limits).
        assert_within_limits(brake_samples(profile, extra_s=0.005), 1e-3)
    assert guard.q[0] <= LIMITS.q_max[0] and abs(guard.v[0]) < 0.05  # it crept to the limit and waits


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


READY = np.asarray(READY_POSE)
AT_REST = np.stack([READY, np.zeros(7), np.zeros(7)])  # (3, D): the state planned from


def running_watchdog(config: SafetyConfig | None = None) -> tuple[SafetyWatchdog, int]:
    """A watchdog that has seen enough frames to run, and the next frame number."""
    clock = Clock()
    dog = SafetyWatchdog(None, config or SafetyConfig(), FrankaConfig(), clock=clock)
    assert dog.mode is SafetyState.HOLDING and dog.state == "holding"
    n = dog.config.resume_after_frames
    for k in range(n):
        clock.t = k * FRAME_S
        q, acc = dog.guard_command(READY + 0.01, np.ones(7), state=AT_REST)
        assert np.array_equal(q, READY) and acc is None  # holding: where the arm is, not the planner's
        dog.observe(obs(k))
        assert dog.mode is (SafetyState.RUNNING if k == n - 1 else SafetyState.HOLDING)
    assert dog.state == "running"
    q, acc = dog.guard_command(READY, np.zeros(7), state=AT_REST)  # the first command seeds the guard
    assert q is not None and np.array_equal(acc, np.zeros(7))
    assert [e.kind for e in dog.events] == ["holding", "resumed"]
    return dog, n


def drive(dog: SafetyWatchdog, k0: int, seconds: float, stream: bool = True, speed: float = 1.5) -> list:
    """Run the loop at 1 kHz: a frame every 1/120 s (if ``stream``), an MPC step every 20 ms, ticks.

    Returns ``(time the target is for, target)`` of what the MPC part sent the arm.
    """
    clock = dog.clock
    sent = []
    q = READY.copy()
    start_ms = round(clock.t * 1000) + 1
    for ms in range(start_ms, start_ms + round(seconds * 1000)):
        clock.t = ms / 1000.0
        if stream and clock.t >= k0 * FRAME_S:
            dog.observe(obs(k0))
            k0 += 1
        if ms % 20 == 0:
            ramp = min(1.0, (clock.t - start_ms / 1000) / 0.5)  # speed up over 0.5 s
            target, _ = dog.guard_command(q + speed * ramp * 0.02)
            sent.append((clock.t + 0.02, target))
            q = target
        assert dog.tick() is None  # the planner is alive: the watchdog's thread sends nothing
    return sent


def test_stream_stops_then_the_arm_brakes_within_limits_and_holds():
    dog, k = running_watchdog()
    drive(dog, k, 0.6)  # the arm moves at 1.5 rad/s on every joint
    assert dog.mode is SafetyState.RUNNING and np.allclose(dog.guard.v, 1.5)
    last_frame_s = dog.frames.last_time
    sent = drive(dog, 10**9, 0.5, stream=False)  # the stream stops
    kinds = [e.kind for e in dog.events]
    assert kinds[-3:] == ["stale", "braking", "holding"]
    stale = next(e for e in dog.events if e.kind == "stale")
    assert stale.time_s <= last_frame_s + 0.05 + 0.002  # noticed within the limit plus a tick
    q = np.stack([target for t, target in sent if t >= stale.time_s])  # every 20 ms
    assert_within_limits(q, 0.02)
    np.testing.assert_array_equal(q[-1], q[-2])  # stopped
    profile = dog.brake_profile
    assert_within_limits(brake_samples(profile), 1e-3)  # and so is the stop at 1 kHz
    np.testing.assert_array_equal(q[-1], profile.sample(profile.t0 + profile.duration_s)[0])
    held = next(e for e in dog.events if e.kind == "holding" and e.time_s > 0.2)
    assert held.time_s - stale.time_s <= 1.5 / 10.0 + 0.01  # v / a_max plus the jerk ramps
    assert dog.mode is SafetyState.HOLDING


def test_a_nan_frame_stops_the_arm():
    dog, k = running_watchdog()
    nan = obs(k).joints.copy()
    nan[5] = np.nan  # the left wrist, reported as observed
    assert not dog.observe(obs(k, nan))
    assert dog.mode is SafetyState.BRAKING
    fault = dog.events[-2]
    assert fault.kind == "implausible" and "LWristOut" in fault.detail and "finite" in fault.detail
    q, acc = dog.guard_command(READY + 0.01, np.ones(7))
    np.testing.assert_array_equal(q, READY)  # the planner is no longer obeyed: the stop (at rest)
    assert acc is None


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (lambda j: j + np.array([1.0, 0.0, 0.0]), "m/s"),  # the body teleports 1 m in one frame
        (lambda j: j + np.where(np.arange(8)[:, None] == 3, 0.3, 0.0), "bone"),  # an elbow jumps 30 cm
        (lambda j: j * 10.0, "m"),  # a bone of several metres
    ],
)
def test_implausible_frames_stop_the_arm(change, words):
    dog, k = running_watchdog()
    assert not dog.observe(obs(k, change(obs(k).joints)))
    fault = next(e for e in dog.events if e.kind == "implausible")
    assert words in fault.detail
    assert dog.mode is SafetyState.BRAKING


def test_resumes_only_after_n_consecutive_good_frames():
    config = SafetyConfig(resume_after_frames=5)
    dog, k = running_watchdog(config)
    dog.report_forecast_failure("forecaster raised RuntimeError('boom')")
    assert dog.mode is SafetyState.BRAKING
    while dog.mode is SafetyState.BRAKING:  # at rest already: the stop is short
        dog.clock.t += 1e-3
        dog.tick()
    assert dog.mode is SafetyState.HOLDING
    missing = np.zeros(8, bool)
    missing[6] = True
    for _ in range(4):
        dog.clock.t = k * FRAME_S
        dog.observe(obs(k))
        k += 1
    dog.clock.t = k * FRAME_S
    assert not dog.observe(obs(k, missing=missing))  # an occluded joint: not fresh, but no fault
    k += 1
    assert dog.mode is SafetyState.HOLDING
    dog.clock.t += 0.06  # a gap longer than stale_after_s: the count starts again
    dog.tick()
    k = round(dog.clock.t / FRAME_S) + 1
    for i in range(5):
        dog.clock.t = k * FRAME_S
        dog.observe(obs(k))
        k += 1
        assert dog.mode is (SafetyState.RUNNING if i == 4 else SafetyState.HOLDING)
    assert dog.events[-1].kind == "resumed"


@dataclass
class Step:
    """The fields of the live loop's step that the watchdog reads (``manicast.runtime.live``)."""

    command: SimpleNamespace
    state: np.ndarray
    compute_ms: float


def step(q: np.ndarray, compute_ms: float = 12.0) -> Step:
    return Step(SimpleNamespace(position=q, acceleration=np.zeros(7)), AT_REST, compute_ms)


def test_mpc_overrun_forecast_failure_and_bad_commands_are_faults():
    for fault in (
        lambda d: d.report_mpc_step(0.065),  # longer than the 3 periods a late step may take
        lambda d: d.report_mpc_step(float("nan")),
        lambda d: d.filter(step(READY, compute_ms=65.0), d.clock()),
        lambda d: [d.report_mpc_step(0.025) for _ in range(3)],  # 3 late in a row
        lambda d: d.report_forecast_failure("forecast is not finite"),
        lambda d: d.forecast_failed(RuntimeError("boom")),
        lambda d: d.guard_command(np.full(7, np.nan)),
        lambda d: d.guard_command(np.zeros(6)),
    ):
        dog, _ = running_watchdog()
        dog.report_mpc_step(0.019)  # within the deadline: nothing
        assert dog.filter(step(READY), dog.clock())[0] is not None and dog.mode is SafetyState.RUNNING
        fault(dog)
        assert dog.mode is SafetyState.BRAKING
        q, acc = dog.guard_command(READY + 0.5)
        assert np.array_equal(q, READY) and acc is None  # the stop's target, not the planner's
    assert dog.events[-2].kind == "command_rejected"


def test_filter_passes_the_loops_step_and_its_acceleration():
    dog, _ = running_watchdog()
    q = READY + 0.0001
    target, acc = dog.filter(step(q), dog.clock())
    assert target is q and np.array_equal(acc, np.zeros(7))  # unchanged: the planner's own
    target, acc = dog.filter(step(q + 1.0), dog.clock())  # 50 rad/s: clipped
    assert acc is None and np.abs(target - q).max() <= 0.0001 + 10.0 * 0.02**2 + 1e-12  # v P + a_max P^2
    assert dog.commands_clipped == 1 and dog.events[-1].kind == "command_clipped"


def test_a_silent_planner_leads_to_braking():
    dog, k = running_watchdog()
    for ms in range(1, 400):  # frames keep coming, no command
        dog.clock.t = k * FRAME_S + ms / 1000
        if ms % 8 == 0:
            dog.observe(obs(k + ms // 8))
        dog.tick()
    kinds = [e.kind for e in dog.events]
    assert kinds[:5] == ["holding", "resumed", "planner_silent", "braking", "holding"]
    assert dog.events[2].time_s == pytest.approx(dog.events[1].time_s + 0.1, abs=2e-3)
    # Fresh frames resume it, and the planner's silence brakes it again.
    assert kinds[5:8] == ["resumed", "planner_silent", "braking"]


def test_events_stay_in_time_order():
    dog, k = running_watchdog()
    dog.clock.t = 1.0
    dog.report_forecast_failure("boom")
    nan = obs(k).joints.copy()
    nan[0] = np.nan
    dog.observe(obs(k, nan), now_s=0.9)  # it arrived before the first fault was recorded
    assert dog.events[-1].kind == "implausible" and dog.events[-1].time_s == 1.0
    times = [e.time_s for e in dog.events]
    assert times == sorted(times)


def test_a_fault_before_any_command_just_holds():
    dog = SafetyWatchdog(None, clock=Clock())
    for k in range(12):
        dog.observe(obs(k))
    dog.report_forecast_failure("no history yet")
    assert dog.mode is SafetyState.HOLDING and dog.events[-1].detail == "no command was sent yet"


def test_records_and_config_errors():
    dog, _ = running_watchdog()
    records = dog.records()
    assert records[0] == {"time_s": 0.0, "kind": "holding", "detail": "no data yet"}
    assert set(records[1]) == {"time_s", "kind", "detail"}
    with pytest.raises(ValueError, match="stale_after_s"):
        SafetyConfig(stale_after_s=0.0)
    with pytest.raises(ValueError, match="resume_after_frames"):
        SafetyConfig(resume_after_frames=0)
    with pytest.raises(TypeError, match="must be a Fault"):
        dog.fault("stale", "a string is not a fault kind")  # type: ignore[arg-type]
    with pytest.raises(RuntimeError, match="no target to hold"):
        SafetyWatchdog(None, clock=Clock()).guard_command(READY)  # holding, and no state to hold at


class StampedClock:
    """The watchdog's clock (perf_counter), remembering each thread's last reading."""

    def __init__(self) -> None:
        self.local = threading.local()

    def __call__(self) -> float:
        self.local.t = time.perf_counter()
        return self.local.t

    def target_time(self) -> float:
        """The time the target being sent is for: one command period after the sender's reading."""
        return self.local.t + 0.02


class RecordingArm:
    """A joint-position arm that goes where it is told, recording each target with ``stamp()``."""

    capabilities = ArmCapabilities(stop=FrankaConfig().limits)

    def __init__(self, stamp) -> None:
        self.stamp = stamp
        self.q = READY.copy()
        self.targets: list[np.ndarray] = []
        self.times: list[float] = []
        self.lock = threading.Lock()

    def state(self) -> ArmState:
        with self.lock:
            return ArmState(time.perf_counter(), self.q.copy(), np.zeros(7))

    def command(self, q_target: np.ndarray, acceleration: np.ndarray | None = None) -> None:
        with self.lock:
            self.targets.append(np.asarray(q_target).copy())
            self.times.append(self.stamp())
            self.q = self.targets[-1]

    def close(self) -> None:
        pass


def test_own_thread_brakes_when_everything_else_is_dead():
    clock = StampedClock()
    arm = RecordingArm(clock.target_time)
    with SafetyWatchdog(arm, clock=clock) as dog:  # ticks at 500 Hz on its own thread
        k, n, q = 0, 0, READY.copy()
        while n < 20:  # stream and planner, in real time
            dog.observe(obs(k))
            k += 1
            if k % 2 == 0:
                n += dog.mode is SafetyState.RUNNING
                q, _ = dog.guard_command(q + min(1.0, n / 20) * 0.02, state=AT_REST)  # up to 1 rad/s
            time.sleep(1 / 120)
        assert len(arm.targets) == 0  # the planner was alive: the watchdog sent nothing itself
        # Now nothing calls it any more (stream and planner dead): its thread must stop the arm.
        deadline = time.monotonic() + 10.0
        while dog.mode is not SafetyState.HOLDING and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.2)
    assert dog.mode is SafetyState.HOLDING and dog._thread is None
    kinds = [e.kind for e in dog.events]
    assert kinds[:2] == ["holding", "resumed"] and kinds[-2:] == ["braking", "holding"]
    assert kinds[2] in ("stale", "planner_silent")
    assert len(arm.targets) >= 2  # one per command period while braking, the stop last
    profile = dog.brake_profile
    np.testing.assert_array_equal(arm.targets[-1], profile.sample(profile.t0 + profile.duration_s)[0])
    divided_differences_within_limits(np.array(arm.times), np.stack(arm.targets))


def divided_differences_within_limits(times: np.ndarray, q: np.ndarray) -> None:
    """Divided differences of samples at irregular times bound the derivatives: 1, 2 and 6 x f[...]."""
    d1 = np.diff(q, axis=0) / np.diff(times)[:, None]
    d2 = np.diff(d1, axis=0) / (times[2:] - times[:-2])[:, None]
    d3 = np.diff(d2, axis=0) / (times[3:] - times[:-3])[:, None]
    assert (np.abs(d1) <= V_MAX * (1 + 1e-6)).all()
    assert (2 * np.abs(d2) <= A_MAX * (1 + 1e-6)).all()
    assert (6 * np.abs(d3) <= J_MAX * (1 + 1e-6)).all()


def run_then_kill_the_stream(
    server: NatNetServer, source: NatNetHumanSource, dog: SafetyWatchdog, arm: RecordingArm
) -> None:
    """Run the human and planner threads until the arm moves, close the server, wait for HOLDING."""
    stop = threading.Event()

    def stream() -> None:  # the human thread: every frame to the watchdog
        while not stop.is_set():
            for o in source.poll():
                dog.observe(o)
            time.sleep(0.002)

    def planner() -> None:  # a 50 Hz MPC part moving joint 1 at 0.2 rad/s, sending what the hook says
        q = READY.copy()
        while not stop.is_set():
            step = q.copy()
            step[0] += 0.2 * 0.02
            q, acceleration = dog.guard_command(step, state=np.stack([q, np.zeros(7), np.zeros(7)]))
            arm.command(q, acceleration)
            time.sleep(0.02)

    threads = [threading.Thread(target=f, daemon=True) for f in (stream, planner)]
    try:
        for t in threads:
            t.start()
        deadline = time.monotonic() + 20.0
        while not any(e.kind == "resumed" for e in dog.events) and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.3)  # the arm moves
        assert dog.mode is SafetyState.RUNNING, dog.events
        server.close()  # the stream dies mid-run
        deadline = time.monotonic() + 20.0
        while dog.mode is not SafetyState.HOLDING and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        stop.set()
        for t in threads:
            t.join(2.0)
        dog.close()
        source.close()
        server.close()


def test_killing_a_natnet_stream_mid_run_stops_the_arm_within_limits():
    pytest.importorskip("natnet", reason="the NatNet source needs the natnet package (extra 'live')")
    from manicast.data.synth.generate import generate_episode, participants
    from manicast.runtime.natnet_server import NatNetServer, StreamConfig
    from manicast.runtime.natnet_source import NatNetHumanSource, NatNetSourceConfig

    episode = generate_episode("handover", 3, participants(0), 0, quick=True).episode
    person = next(iter(episode.persons))
    clock = StampedClock()
    arm = RecordingArm(clock.target_time)  # each target stamped with the time it is for
    server = NatNetServer(episode, StreamConfig(command_port=0)).start()
    source = NatNetHumanSource(NatNetSourceConfig(command_port=server.port, marker_set=person)).connect()
    dog = SafetyWatchdog(arm, clock=clock).start()
    run_then_kill_the_stream(server, source, dog, arm)
    kinds = [e.kind for e in dog.events]
    assert kinds[-3:] == ["stale", "braking", "holding"], kinds
    braking = next(e.time_s for e in dog.events if e.kind == "braking")
    after = np.array(arm.times) >= braking
    times, q = np.array(arm.times)[after], np.stack(arm.targets)[after]
    divided_differences_within_limits(times, q)  # the braking commands, at whatever times they went out
    profile = dog.brake_profile
    stop_q, stop_v, _ = profile.sample(profile.t0 + profile.duration_s)
    np.testing.assert_array_equal(q[-1], stop_q)  # the last target is the stop ...
    assert np.all(stop_v == 0.0) and times[-1] >= profile.t0 + profile.duration_s  # ... at rest


def test_late_mpc_steps_are_tolerated_while_the_shifted_plan_covers_them():
    dog, _ = running_watchdog()
    for _ in range(3):  # late, on time, late, ...: never two in a row
        dog.report_mpc_step(0.035)
        dog.report_mpc_step(0.012)
    assert dog.mode is SafetyState.RUNNING and dog.mpc_late_steps == 3
    assert [e.kind for e in dog.events[-3:]] == ["mpc_late"] * 3
    assert "35.0 ms after its tick (period 20.0 ms); 1 late in a row" in dog.events[-1].detail
    dog.report_mpc_step(0.021)
    dog.report_mpc_step(0.059)  # 2 late in a row, each within 3 periods: tolerated
    assert dog.mode is SafetyState.RUNNING
    dog.report_mpc_step(0.021)  # the third in a row
    assert dog.mode is SafetyState.BRAKING
    assert dog.events[-2].kind == "mpc_overrun" and "3 late in a row" in dog.events[-2].detail
    strict, _ = running_watchdog(SafetyConfig(mpc_late_allowed=0))  # every late step brakes
    strict.report_mpc_step(0.0201)
    assert strict.mode is SafetyState.BRAKING
    with pytest.raises(ValueError, match="mpc_late_allowed"):
        SafetyConfig(mpc_late_allowed=-1)


def test_stopped_share_counts_braking_and_holding_after_the_first_resume():
    dog, k = running_watchdog()  # resumed at (n - 1) frames
    first = dog.events[-1].time_s
    assert dog.stopped_share(first) is None  # no time since the resume yet
    dog.fault(Fault.FORECAST_FAILURE, "test", first + 1.0)  # running for 1 s, then stopped
    assert dog.stopped_share(first + 2.0) == pytest.approx(0.5)
    dog.tick(first + 2.0)  # the stop is long done: holding
    for i in range(dog.config.resume_after_frames):  # 0.1 s of fresh frames resume it at first + 2.1 s
        dog.observe(obs(k + i), first + 2.0 + (i + 1) * FRAME_S)
    assert dog.mode is SafetyState.RUNNING
    resumed = dog.events[-1].time_s
    assert dog.stopped_share(first + 4.0) == pytest.approx((resumed - first - 1.0) / 4.0)


def test_every_fault_has_one_reaction_and_an_arm_error_ends_without_braking():
    assert set(REACTIONS) == set(Fault)
    assert {r for r, _ in REACTIONS.values()} == set(Reaction)
    dog, _ = running_watchdog()
    dog.arm_failed(RuntimeError("reflex"), dog.clock())
    assert dog.events[-1].kind == "arm_error" and "reflex" in dog.events[-1].detail
    assert dog.mode is SafetyState.RUNNING  # the arm stopped itself: nothing to command
    dog.fault(Fault.STALE, "test", dog.clock())
    assert dog.mode is SafetyState.BRAKING


def test_the_stop_is_planned_with_the_arms_own_profile():
    slow = MotionProfileConfig().motion_limits  # the Franka's generator: 0.5x a_max, 0.1x j_max
    dog, _ = running_watchdog()
    own = SafetyWatchdog(None, SafetyConfig(), FrankaConfig(), clock=dog.clock, stop=slow)
    for d in (dog, own):
        d.guard.reset(np.asarray(READY_POSE), np.full(7, 0.5), np.zeros(7))
        d.mode = SafetyState.RUNNING
        d.fault(Fault.FORECAST_FAILURE, "test", 0.0)
    assert dog.brake_profile is not None and own.brake_profile is not None
    # 0.5 rad/s at 5 rad/s^2 and 500 rad/s^3 (a_max/j_max time 10 ms) vs 10 and 5000 (2 ms).
    assert own.brake_profile.duration_s == pytest.approx(0.5 / 5.0 + 5.0 / 500.0, rel=1e-9)
    assert dog.brake_profile.duration_s == pytest.approx(0.5 / 10.0 + 10.0 / 5000.0, rel=1e-9)
    assert "stopping in 0.110 s" in own.events[-1].detail and "rest at" in own.events[-1].detail
