"""The Franka arm through pylibfranka against franka-sim (a libfranka-protocol server, MuJoCo).

franka-sim lives in its own virtual environment (it pins numpy 1.26 and mujoco < 3.3): set
``MANICAST_FRANKA_SIM_VENV`` to it, or make it at ``.venv-franka-sim`` in the repository root
(docs/live.md). Without it, or without pylibfranka, these tests skip.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import os
import re
import signal
import subprocess
import time
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pytest

from manicast.runtime.interfaces import Arm

REPO = Path(__file__).resolve().parents[2]
SIM_VENV = Path(os.environ.get("MANICAST_FRANKA_SIM_VENV", REPO / ".venv-franka-sim"))

pytest.importorskip("pylibfranka", reason="the Franka arm needs pylibfranka (extra 'live')")
if not (SIM_VENV / "bin" / "run-franka-sim-server").exists():
    pytest.skip(
        f"franka-sim is not installed at {SIM_VENV} (set MANICAST_FRANKA_SIM_VENV; docs/live.md)",
        allow_module_level=True,
    )

from manicast.robot.config import FrankaConfig  # noqa: E402
from manicast.runtime.franka_arm import FrankaArm, FrankaArmConfig  # noqa: E402
from manicast.runtime.safety import Fault, SafetyConfig, SafetyState, SafetyWatchdog  # noqa: E402


def test_unreachable_robot_is_a_connection_error():
    # Runs before the module's franka-sim starts: nothing listens on port 1337 yet.
    with pytest.raises(ConnectionError, match="127.0.0.2"):
        FrankaArm(FrankaArmConfig(host="127.0.0.2")).connect()


def _default_sigint() -> None:
    # A process started in the background by a non-interactive shell inherits SIGINT ignored, and
    # franka-sim (Python) then ignores the SIGINT that stops it: the fixture waited its 20 s and
    # killed it in every such run (measured). Reset it in the server's process.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@contextlib.contextmanager
def franka_sim_server(workdir: Path):
    """franka-sim on 127.0.0.1:1337 with the mesh-free model, enforcing the FR3 motion limits.

    ``--enforce-motion-limits`` makes it abort a motion whose commands break a limit (velocity,
    acceleration, jerk, position of the commanded signal) as the robot does; the arm then raises.
    """
    out = workdir / "fr3_mesh_free.xml"
    python = SIM_VENV / "bin" / "python"
    script = REPO / "src" / "manicast" / "runtime" / "franka_sim_model.py"
    subprocess.run([str(python), str(script), str(out)], check=True, timeout=120)
    env = dict(os.environ, FR3_MJCF=str(out))
    log = (workdir / "franka_sim.log").open("wb")
    server = subprocess.Popen(
        [str(SIM_VENV / "bin" / "run-franka-sim-server"), "--no-gripper", "--enforce-motion-limits"],
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
        preexec_fn=_default_sigint,
    )
    try:
        check = subprocess.run(
            [str(SIM_VENV / "bin" / "franka-sim-check"), "--timeout", "60"], capture_output=True, text=True
        )
        assert check.returncode == 0, check.stderr
        # libfranka's port is fixed: another franka-sim (another checkout's tests) makes this one
        # exit, and the check above would have been answered by that one.
        assert server.poll() is None, (
            f"franka-sim exited: is port 1337 in use? ({workdir / 'franka_sim.log'})"
        )
        yield "127.0.0.1"
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.wait(timeout=20)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()
        log.close()


def limit_violations(workdir: Path, since: int = 0) -> list[str]:
    """The motion-limit violations franka-sim logged (its log in ``workdir``) after byte ``since``."""
    text = (workdir / "franka_sim.log").read_bytes()[since:].decode("utf-8", errors="replace")
    return [line for line in text.splitlines() if "motion limit violated" in line]


def log_size(workdir: Path) -> int:
    """Bytes franka-sim has logged so far (for :func:`limit_violations`)."""
    return (workdir / "franka_sim.log").stat().st_size


#: The real-time tests (a 1 kHz loop in Python, a target every 20 ms, the whole closed loop) run
#: by default (CI too); ``MANICAST_FRANKA_SKIP_REALTIME=1`` skips them (e.g. on a machine too loaded
#: for a 1 kHz loop). Pass rate measured in docs/live.md ("The arm").
REALTIME = pytest.mark.skipif(
    os.environ.get("MANICAST_FRANKA_SKIP_REALTIME") == "1",
    reason="real-time franka-sim tests skipped (MANICAST_FRANKA_SKIP_REALTIME=1)",
)


#: A wait in ``readOnce`` this long (ms) means franka-sim published no state for five 1 ms cycles
#: (the loop's waits are 1-3 ms otherwise; the reflexes traced followed stalls of 6-32 ms): the
#: robot never does that (it publishes every 1 ms; the FR3 aborts with
#: ``communication_constraints_violation`` after 20 lost cycles rather than stall and burst).
SIM_STALL_MS = 5.0


def sim_stall_before_reflex(error: str) -> float | None:
    """The longest ``readOnce`` wait (ms) in the 1 kHz trace of a reflex abort, or None.

    ``FrankaArm``'s error carries the trace of the last cycles (``_Trace.describe``: time, elapsed,
    success rate, read wait, work, ...). None when ``error`` is not a reflex abort with a trace.
    """
    if "aborted by reflex" not in error or "last cycles:" not in error:
        return None
    tail = error.split("last cycles:", 1)[1].split("max|qdd| joint", 1)[-1].split("(inputs:")[0]
    values = tail.split()
    rows = [values[i : i + 10] for i in range(0, len(values) - 9, 10)]
    waits = [float(row[3]) for row in rows]
    return max(waits) if waits else None


def skip_if_sim_stalled(error: str, test: str = "") -> None:
    """Skip the test when ``error`` is a reflex abort after a franka-sim stall of SIM_STALL_MS or more.

    franka-sim 1.1.7 stalled and then sent the missed states in one burst: its rewind of a late
    answer then differences our next command over the whole run of lost cycles, which no client
    can satisfy (docs/live.md, "The arm"; test_runtime_franka_motion_resync.py).
    """
    stall = sim_stall_before_reflex(error)
    if stall is not None and stall >= SIM_STALL_MS:
        where = f"{test}: " if test else ""  # a skip reports the wrapper's line, not the test's
        reason = f"franka-sim published no state for {stall:.1f} ms before the reflex (its burst bug)"
        pytest.skip(where + reason)


def test_the_stall_before_a_reflex_is_read_from_the_arms_trace():
    # The rule above reads the trace FrankaArm's error carries; a trace written by the arm's own
    # _Trace, with one 6.5 ms wait in readOnce among 1 ms ones.
    from types import SimpleNamespace

    from manicast.robot.config import READY_POSE
    from manicast.runtime.franka_arm import _Trace
    from manicast.runtime.franka_motion import JointMotionGenerator, MotionProfileConfig

    generator = JointMotionGenerator(np.array(READY_POSE), MotionProfileConfig())
    trace = _Trace()
    for k, wait_ms in enumerate([0.7, 0.8, 6.5, 0.7]):
        state = SimpleNamespace(
            time=SimpleNamespace(to_sec=lambda k=k: k * 1e-3),
            control_command_success_rate=1.0,
            q_d=np.zeros(7),
            dq_d=np.zeros(7),
            ddq_d=np.zeros(7),
        )
        trace.record(state, 1.0, (wait_ms, 0.2), generator)
    reflex = 'libfranka: motion aborted by reflex! ["joint_motion_generator_velocity_discontinuity"]'
    error = f"Franka at 127.0.0.1: control loop stopped: {reflex}\nlast cycles:\n{trace.describe()}"
    assert sim_stall_before_reflex(error) == pytest.approx(6.5)
    assert sim_stall_before_reflex(error.replace("aborted by reflex", "stopped")) is None
    with pytest.raises(pytest.skip.Exception, match="^a_test: franka-sim published no state for 6.5 ms"):
        skip_if_sim_stalled(error, "a_test")
    skip_if_sim_stalled(error.replace("6.50", "4.90"))  # a short wait: no skip, the test fails


def skips_on_sim_stall(test):
    """Skip ``test`` when the arm aborted on a reflex that followed a franka-sim stall (the reason says so).

    The same rule as the closed-loop tests (``test_runtime_franka_loop.py``): franka-sim 1.1.7,
    stalled for :data:`SIM_STALL_MS` or more, sends the missed states in a burst and then judges
    our next command over the whole run of lost cycles, which no client can satisfy; the robot
    never stalls so. Any other reflex, and every check of a run without one, fails the test.
    """

    @functools.wraps(test)
    def run(*args: Any, **kwargs: Any) -> None:
        try:
            test(*args, **kwargs)
        except RuntimeError as err:
            skip_if_sim_stalled(str(err), test.__name__)
            raise

    return run


@pytest.fixture(scope="module")
def franka_sim(tmp_path_factory):
    workdir = tmp_path_factory.mktemp("franka")
    with franka_sim_server(workdir) as host:
        yield host, workdir


def test_arm_reads_state_and_reaches_a_target(franka_sim):
    host, workdir = franka_sim
    start_log = log_size(workdir)
    with FrankaArm(FrankaArmConfig(host=host)) as arm:
        assert isinstance(arm, Arm)
        s0 = arm.state()
        assert s0.q.shape == (7,) and s0.qd.shape == (7,) and np.isfinite(s0.q).all()
        target = s0.q.copy()
        target[0] += 0.2
        target[3] -= 0.1
        arm.command(target)
        assert arm.wait_until(target, 0.03, timeout_s=30.0), (arm.state().q - target).round(3)
        s1 = arm.state()
        assert s1.time_s > s0.time_s and arm.states_read > 10
        with pytest.raises(ValueError, match=r"q_target\[3\].*outside the limits"):
            arm.command(np.where(np.arange(7) == 3, 0.5, target))  # joint 4 must stay below -0.1518
        with pytest.raises(ValueError, match="finite"):
            arm.command(np.full(7, np.nan))
        with pytest.raises(ValueError, match="shape"):
            arm.command(np.zeros(6))
    arm.close()  # idempotent
    with pytest.raises(RuntimeError, match="not connected"):
        arm.state()
    assert limit_violations(workdir, start_log) == []


@REALTIME
@skips_on_sim_stall
def test_a_target_every_20_ms_is_followed_within_the_limits(franka_sim):
    # The 50 Hz MPC's pattern: a new target every 20 ms (a 0.2 rad, 0.5 Hz sine on joints 1 and
    # 4) for 3 s. Before the arm's own motion generator this blew franka-sim's state up within
    # 0.9 s. franka-sim enforces the motion limits (it would abort the motion and the arm raise).
    host, workdir = franka_sim
    start_log = log_size(workdir)
    limits = FrankaArmConfig().motion.limits
    with FrankaArm(FrankaArmConfig(host=host)) as arm:
        q0 = arm.state().q.copy()
        start = time.monotonic()
        measured, commanded = [], []
        while (t := time.monotonic() - start) < 3.0:
            target = q0 + np.sin(np.pi * t) * np.array([0.2, 0, 0, 0.1, 0, 0, 0])
            arm.command(target)
            time.sleep(0.02)
            measured.append(arm.state())
            commanded.append(arm.commanded())
        arm.command(q0)
        assert arm.wait_until(q0, 0.01, timeout_s=20.0), (arm.state().q - q0).round(3)
        reads, late, resynced = arm.states_read, arm.late_cycles, arm.resynced_values
    q = np.array([s.q for s in measured])
    qd = np.array([s.qd for s in measured])
    assert np.isfinite(q).all() and np.isfinite(qd).all()
    assert (np.abs(qd) <= np.asarray(limits.v_max)).all()
    # The servo follows the command: measured 2 mrad under the shared load (the MPC plans from
    # its command while within 0.05 rad of it, LiveConfig.tracking_tolerance_rad).
    logging.getLogger(__name__).info(
        "20 ms targets: |q - q_c| max %.4f rad, |qd| max %.3f rad/s, %d states, %d late, %d values resynced",
        np.abs(q - np.array(commanded)).max(),
        np.abs(qd).max(),
        reads,
        late,
        resynced,
    )
    assert np.abs(q - np.array(commanded)).max() < 0.02
    assert np.ptp(q[:, 0]) > 0.2  # it moved (0.4 rad peak to peak asked)
    assert reads > 1000 and limit_violations(workdir, start_log) == []


def _logged_stop(detail: str) -> tuple[float, float, np.ndarray]:
    """``(duration s, start s, rest (7,) rad)`` of a watchdog's ``braking`` event detail."""
    match = re.search(r"stopping in ([\d.]+) s from ([\d.]+) s, .* rest at \[([^\]]+)\] rad", detail)
    assert match is not None, detail
    return float(match[1]), float(match[2]), np.array([float(x) for x in match[3].split(",")])


def _stop_on_franka_sim(host: str, stop) -> tuple[Any, str, np.ndarray, np.ndarray, np.ndarray]:
    """Move joints 1 and 4 at 1 rad/s through a watchdog, fault, go on as the loop does.

    Everything runs on the robot's clock (its state's time, seconds): franka-sim on a loaded
    machine runs slower than the wall clock, and the stop is a motion in the robot's time.
    Returns the watchdog's stop (:class:`~manicast.runtime.safety.BrakeProfile`), its braking
    event's detail, and from the fault on the measured ``(N, 7)`` positions, the ``(N, 7)``
    commands the arm's generator sent and their ``(N,)`` robot times. The arm then goes back to
    where it started. ``stop``: the limits the watchdog plans
    the stop with (None: the arm's own, ``arm.capabilities.stop``).
    """
    direction = np.array([1.0, 0, 0, -0.5, 0, 0, 0])
    with FrankaArm(FrankaArmConfig(host=host)) as arm:

        def clock() -> float:
            return arm.state().time_s

        dog = SafetyWatchdog(arm, SafetyConfig(), FrankaConfig(), clock=clock, period_s=0.02, stop=stop)
        q0 = arm.state().q.copy()
        dog.guard.reset(q0)
        dog.mode = SafetyState.RUNNING  # driven by hand: no stream here, and no thread ticking
        start = next_command = clock()
        times, q, qd, q_c = [], [], [], []
        fault_s = None
        while (now := clock()) - start < 2.3:
            t = now - start
            if fault_s is None and t >= 0.8:  # 0.4 s ramp to 1 rad/s, 0.4 s at it, then the fault
                fault_s = now
                dog.fault(Fault.STALE, "test: the stream stopped", fault_s)
            if now >= next_command:  # a 50 Hz loop sending what the watchdog answers
                travelled = 1.25 * t * t if t < 0.4 else 0.2 + (t - 0.4)
                target, _ = dog.guard_command(q0 + travelled * direction, None, now)
                if target is not None:  # None: the arm brakes itself (capabilities.brakes_itself)
                    arm.command(target)
                next_command += 0.02
            if fault_s is not None:
                state = arm.state()
                times.append(state.time_s)
                q.append(state.q.copy())
                qd.append(state.qd.copy())
                q_c.append(arm.commanded().copy())
            time.sleep(0.001)
        detail = next(e.detail for e in reversed(dog.events) if e.kind == "braking")
        arm.command(q0)  # back where it started: the next stop starts from the same pose
        assert arm.wait_until(q0, 0.01, timeout_s=20.0), (arm.state().q - q0).round(3)
    assert fault_s is not None and dog.brake_profile is not None
    return dog.brake_profile, detail, np.array(q), np.array(q_c), np.array(times)


def _settled(q: np.ndarray, times: np.ndarray, rest: np.ndarray, within_rad: float = 1e-3) -> float:
    """When every joint is within ``within_rad`` of ``rest`` from then on (the time of the first sample)."""
    away = np.flatnonzero(np.abs(q - rest).max(axis=1) > within_rad)
    return float(times[min(away[-1] + 1, len(times) - 1)]) if away.size else float(times[0])


#: Tolerances of the logged stop against franka-sim's (robot time, 1 rad/s; docs/live.md "The
#: stop"). Two claims, measured apart because they have different owners:
#:
#: * The log is the stop the arm is *told* to make: the Franka brakes itself (FrankaArm.brake: its
#:   1 kHz generator stops from its own commanded state within the stop limits the watchdog plans
#:   the logged stop with). Measured idle, 8 stops: the command settled (every joint within 1 mrad
#:   of the logged rest from then on) 5-6 ms after the logged profile did, and rested 0.33-0.40 mrad
#:   from the logged rest (the brake starts a cycle or few after the state brake() returns). So:
#:   the command settles within COMMAND_SETTLE_S of the log, and rests within REST_TOL_RAD of it.
#: * The arm follows its command: franka-sim's joint-impedance servo overshoots the rest by 1.4-5.4
#:   mrad after the command stops and decays with ~80 ms, by an amount that changes from run to
#:   run from the same pose (q - q_c during the stop 1.4-9.0 mrad). An earlier check that the
#:   *measured* arm settle within 1 mrad at most 0.15 s after the log measured that overshoot
#:   (0.06-0.16 s here, 0.174 s in a CI run) and failed on it. Now: the measured arm is within
#:   REST_TOL_RAD of the logged rest from SETTLE_LATE_S after the logged stop on (measured
#:   0.125-0.189 s after the fault, i.e. at most 27 ms after the log; 0.109-0.183 s with two
#:   CPU-bound processes beside it), and rests within REST_TOL_RAD of it at the end. |q - q_c| is
#:   logged, not checked (9-15 mrad with those two processes): the 20 ms-target test bounds it.
#:
#: Planned with the datasheet's limits the log's rest is 4 cm off the arm's (the next test).
REST_TOL_RAD = 0.005
COMMAND_SETTLE_S = 0.02
SETTLE_LATE_S = 0.15


class _StopComparison(NamedTuple):
    """A logged stop against franka-sim's: settling times in s from the stop's start, offsets in rad."""

    logged_s: float  # the logged profile within 1 mrad of its rest from then on
    commanded_s: float  # the generator's command within 1 mrad of the logged rest from then on
    measured_s: float  # the measured arm within REST_TOL_RAD of the logged rest from then on
    command_off: float  # |last command - logged rest| max over the joints
    off: float  # |last measured q - logged rest| max over the joints
    tracking: float  # |q - q_c| max over the samples and joints


def _compare(profile: Any, q: np.ndarray, q_c: np.ndarray, times: np.ndarray) -> _StopComparison:
    """Compare a logged stop with the measured ``(N, 7)`` positions and commands at ``(N,)`` robot times."""
    logged_t = profile.t0 + np.linspace(0.0, profile.duration_s + 0.1, 2001)
    logged_q = np.array([profile.sample(t)[0] for t in logged_t])
    return _StopComparison(
        logged_s=_settled(logged_q, logged_t, profile.q_end) - profile.t0,
        commanded_s=_settled(q_c, times, profile.q_end) - profile.t0,
        measured_s=_settled(q, times, profile.q_end, within_rad=REST_TOL_RAD) - profile.t0,
        command_off=float(np.abs(q_c[-1] - profile.q_end).max()),
        off=float(np.abs(q[-1] - profile.q_end).max()),
        tracking=float(np.abs(q - q_c).max()),
    )


@REALTIME
@skips_on_sim_stall
def test_the_stop_the_watchdog_logs_is_the_stop_the_arm_makes(franka_sim):
    host, workdir = franka_sim
    start_log = log_size(workdir)
    profile, detail, q, q_c, times = _stop_on_franka_sim(host, None)
    duration, _, rest = _logged_stop(detail)
    assert duration == pytest.approx(profile.duration_s, abs=1e-3)  # the log says what it planned
    np.testing.assert_allclose(rest, profile.q_end, atol=1e-4)
    c = _compare(profile, q, q_c, times)
    logging.getLogger(__name__).info("stop: logged %.3f s; %s", duration, c)
    # What the arm is told: the logged stop.
    assert abs(c.commanded_s - c.logged_s) <= COMMAND_SETTLE_S, c
    assert c.command_off <= REST_TOL_RAD, c
    # What the arm does: follows it to the logged rest.
    assert c.measured_s - c.logged_s <= SETTLE_LATE_S, c
    assert c.off <= REST_TOL_RAD, c
    assert limit_violations(workdir, start_log) == []


@REALTIME
@skips_on_sim_stall
def test_a_stop_planned_with_the_datasheet_limits_is_not_the_arms(franka_sim):
    # The check above can fail: logged with the FR3 datasheet's acceleration and jerk (what the
    # watchdog planned with before), the stop the log describes is far shorter than the arm's.
    host, _ = franka_sim
    profile, _, q, q_c, times = _stop_on_franka_sim(host, FrankaConfig().limits)
    c = _compare(profile, q, q_c, times)
    logging.getLogger(__name__).info("datasheet stop: %s", c)
    assert c.commanded_s - c.logged_s > COMMAND_SETTLE_S  # told to stop later than this log says
    assert c.off > 5 * REST_TOL_RAD  # and the arm does not rest where this log says
