"""A Franka FR3 as an :class:`~manicast.runtime.interfaces.Arm`, through ``pylibfranka``.

``pylibfranka`` (PyPI, the official libfranka bindings) connects to the robot's FCI (TCP port
1337). The arm runs libfranka's **external joint-position control**: every 1 ms the arm's process
reads the robot state (``ActiveControl.readOnce``) and writes a joint-position command
(``writeOnce``) that our own motion generator
(:class:`~manicast.runtime.franka_motion.JointMotionGenerator`) computes: it moves toward the
newest target that :meth:`FrankaArm.command` set, continuous in position, velocity and acceleration
and within the FR3 velocity, acceleration and jerk limits, however often (the 50 Hz MPC) or far
the target jumps. The robot rejects a command stream that is not; libfranka's own
``AsyncPositionControlHandler`` (used before) re-planned from the measured state at every new target
and, with a target every 20 ms, commanded joint-1 accelerations of 12,600 rad/s^2 and positions past
the joint limits against franka-sim (docs/live.md).

The connection lives in a **child process** that runs the 1 kHz loop, publishes the newest state
in shared memory and takes the newest target from shared memory. ``readOnce`` keeps Python's GIL
while it blocks, so a reading *thread* in the planner's process slows every torch call of the
planner: measured with franka-sim on this (shared, loaded) 2-core machine, 2,000 small torch
additions took 0.023 s alone and 16 s beside a reading thread.

On a non-realtime kernel (a laptop, CI, ``franka-sim``) libfranka refuses to run unless
``RealtimeConfig.kIgnore`` is given: :attr:`FrankaArmConfig.realtime` ``= "ignore"`` (the default
here; use ``"enforce"`` on the robot's realtime PC). Tested against ``franka-sim`` (docs/live.md).
"""

from __future__ import annotations

import gc
import logging
import math
import multiprocessing as mp
import os
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from manicast.robot.config import NUM_JOINTS
from manicast.runtime.franka_motion import JointMotionGenerator, MotionProfileConfig
from manicast.runtime.interfaces import ArmCapabilities, ArmState

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class FrankaArmConfig:
    """How to reach and drive the arm.

    Attributes:
        host: the robot's (or franka-sim's) address; libfranka uses TCP port 1337.
        realtime: ``"ignore"`` (non-realtime kernel) or ``"enforce"``.
        motion: the 1 kHz motion generator's limits (fractions of the FR3 datasheet's joint limits,
            which every target is also checked against).
        state_timeout_s: how long :meth:`FrankaArm.connect` waits for the first state, seconds.
        stop_timeout_s: how long :meth:`FrankaArm.close` waits for the arm to brake to rest, seconds.
        trace_path: where the arm's process saves its last :data:`TRACE_CYCLES` cycles (a ``.npy``
            of :class:`_Trace` rows) when the control loop ends (at :meth:`FrankaArm.close`, or on
            an error such as a reflex); None: only an error's message gets them (the last 24,
            summarised).
    """

    host: str = "127.0.0.1"
    realtime: str = "ignore"
    motion: MotionProfileConfig = field(default_factory=MotionProfileConfig)
    state_timeout_s: float = 5.0
    stop_timeout_s: float = 5.0
    trace_path: str | None = None

    def __post_init__(self) -> None:
        if self.realtime not in ("ignore", "enforce"):
            raise ValueError(
                f"FrankaArmConfig.realtime must be 'ignore' or 'enforce' (got {self.realtime!r})"
            )
        for name in ("state_timeout_s", "stop_timeout_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"FrankaArmConfig.{name} must be > 0 s (got {value!r})")


def _import_pylibfranka() -> Any:
    try:
        import pylibfranka
    except ImportError as err:  # pragma: no cover - depends on the environment
        raise ImportError("the Franka arm needs pylibfranka: pip install 'manicast[live]'") from err
    return pylibfranka


#: Layout of the shared state: time (s), q (7, rad), dq (7, rad/s), q_c (7, rad: the command),
#: resynchronised joint values (JointMotionGenerator.resynced), late cycles (robot states that came
#: more than 1 ms after the previous one), states read, then dq_c (7, rad/s) and ddq_c (7, rad/s^2):
#: the command's velocity and acceleration.
_N = NUM_JOINTS
_STATE_SIZE = 4 + 3 * _N
_COMMANDED_RATES = _STATE_SIZE
_SHARED_SIZE = _STATE_SIZE + 2 * _N
_RESYNCED = _STATE_SIZE - 3
_LATE = _STATE_SIZE - 2
_COUNT = _STATE_SIZE - 1
#: Layout of the shared target: sequence number, brake flag, q_target (7, rad).
_TARGET_SIZE = 2 + _N
#: Cycles the child loop keeps in its trace (:class:`_Trace`).
TRACE_CYCLES = 256


class _Trace:
    """The child loop's last :data:`TRACE_CYCLES` cycles, for the log when the robot aborts.

    Per cycle (one row): the robot's ``time`` (ms), the ``elapsed`` libfranka reported (ms), its
    ``control_command_success_rate``, the wall time (ms) the loop waited in ``readOnce`` and the
    wall time from the state's arrival to the written command, the commanded state the robot
    reports (``q_d`` rad, ``dq_d`` rad/s, ``ddq_d`` rad/s^2: what it applied or extrapolated
    last, float32 on the wire) and the generator's command written in answer (``q``, ``qd``,
    ``qdd``), ``(7,)`` each.
    """

    COLUMNS = 5 + 6 * _N

    def __init__(self) -> None:
        self.rows = np.zeros((TRACE_CYCLES, self.COLUMNS))
        self.count = 0

    def record(
        self, state: Any, elapsed_ms: float, wall_ms: tuple[float, float], generator: JointMotionGenerator
    ) -> None:
        """Add one cycle (``wall_ms``: the wait in ``readOnce`` and the work after it, ms)."""
        row = self.rows[self.count % TRACE_CYCLES]
        row[0] = round(float(state.time.to_sec()) * 1e3)
        row[1] = elapsed_ms
        row[2] = float(state.control_command_success_rate)
        row[3:5] = wall_ms
        row[5 : 5 + _N] = state.q_d
        row[5 + _N : 5 + 2 * _N] = state.dq_d
        row[5 + 2 * _N : 5 + 3 * _N] = state.ddq_d
        row[5 + 3 * _N : 5 + 4 * _N] = generator.q
        row[5 + 4 * _N : 5 + 5 * _N] = generator.qd
        row[5 + 5 * _N :] = generator.qdd
        self.count += 1

    def last(self) -> np.ndarray:
        """The recorded rows, oldest first ``(n, COLUMNS)``."""
        n = min(self.count, TRACE_CYCLES)
        order = (np.arange(self.count - n, self.count)) % TRACE_CYCLES
        return self.rows[order].copy()

    def describe(self, cycles: int = 24) -> str:
        """The last ``cycles`` cycles as text, one line each.

        Time, elapsed, success rate, the two wall times, and the largest difference (over the
        joints) between the robot's reported ``q_d`` / ``dq_d`` / ``ddq_d`` and the command the
        generator wrote in the previous cycle.
        """
        rows = self.last()
        header = "time_ms elapsed_ms rate read_ms work_ms |q_d-q_prev| |dq_d-qd_prev| |ddq_d-qdd_prev|"
        lines = [header + " max|qdd| joint"]
        for k in range(max(1, rows.shape[0] - cycles), rows.shape[0]):
            robot = rows[k, 5 : 5 + 3 * _N].reshape(3, _N)
            ours = rows[k - 1, 5 + 3 * _N :].reshape(3, _N)
            diff = np.abs(robot - ours).max(axis=1)
            joint = int(np.abs(robot[2] - ours[2]).argmax())
            qdd_max = np.abs(rows[k, 5 + 5 * _N :]).max()
            lines.append(
                f"{rows[k, 0]:.0f} {rows[k, 1]:.0f} {rows[k, 2]:.3f} {rows[k, 3]:.2f} {rows[k, 4]:.2f} "
                f"{diff[0]:.3g} {diff[1]:.3g} {diff[2]:.3g} {qdd_max:.3g} {joint + 1}"
            )
        return "\n".join(lines)


def _start_control(pf: Any, config: FrankaArmConfig) -> tuple[Any, Any]:
    """Robot and its joint-position control (raises ConnectionError with the reason)."""
    realtime = pf.RealtimeConfig.kIgnore if config.realtime == "ignore" else pf.RealtimeConfig.kEnforce
    try:
        robot = pf.Robot(config.host, realtime)
        control = robot.start_joint_position_control(pf.ControllerMode.JointImpedance)
    except (pf.FrankaException, RuntimeError) as err:  # libfranka's exceptions derive from either
        raise ConnectionError(f"cannot drive the Franka at {config.host}:1337: {err}") from err
    return robot, control


class _ChildLoop:
    """The child process's 1 kHz loop: read a state, publish it, take the newest target, write a command."""

    def __init__(self, pf: Any, control: Any, config: FrankaArmConfig, shared: Any, target: Any) -> None:
        self.pf, self.control, self.shared, self.target = pf, control, shared, target
        state, _ = control.readOnce()
        # The first command must continue the robot's own commanded position.
        self.generator = JointMotionGenerator(np.array(state.q_d, dtype=np.float64), config.motion)
        self.seen = 0.0
        self.count = 0
        self.late = 0
        self.trace = _Trace()
        self._publish(state)

    def _publish(self, state: Any) -> None:
        # Never wait for the parent (see _take_target): while it holds the lock, this cycle's
        # state is not published and the next one is.
        lock = self.shared.get_lock()
        if not lock.acquire(False):
            return
        try:
            self.shared[0] = float(state.time.to_sec())
            self.shared[1 : 1 + _N] = list(state.q)
            self.shared[1 + _N : 1 + 2 * _N] = list(state.dq)
            self.shared[1 + 2 * _N : 1 + 3 * _N] = self.generator.q.tolist()
            self.shared[_RESYNCED] = float(self.generator.resynced)
            self.shared[_LATE] = float(self.late)
            self.shared[_COUNT] = float(self.count)
            self.shared[_COMMANDED_RATES : _COMMANDED_RATES + _N] = self.generator.qd.tolist()
            self.shared[_COMMANDED_RATES + _N : _COMMANDED_RATES + 2 * _N] = self.generator.qdd.tolist()
        finally:
            lock.release()

    def _take_target(self) -> None:
        # The parent's thread can hold the lock for milliseconds: preempted, or made to hand
        # Python's GIL to its other threads (the planner's) inside the ``with``. Waiting for it
        # here made this loop answer a state 1.5-5 ms late (measured, docs/live.md); instead a busy
        # lock leaves the target as it is for this cycle.
        lock = self.target.get_lock()
        if not lock.acquire(False):
            return
        try:
            seq, brake, q = self.target[0], self.target[1], list(self.target[2:])
        finally:
            lock.release()
        if seq == self.seen:
            return
        self.seen = seq
        if brake:
            self.generator.brake()
        else:
            self.generator.set_target(np.array(q))

    def cycle(self, finish: bool) -> bool:
        """One control cycle; with ``finish`` it brakes and ends the motion at rest (True: ended)."""
        start = time.perf_counter()
        state, elapsed = self.control.readOnce()
        arrived = time.perf_counter()
        elapsed_s = float(elapsed.to_sec())
        self.count += 1
        self.late += int(elapsed_s > 1.5e-3)
        if finish:
            self.generator.brake()
        else:
            self._take_target()
        reported = (np.asarray(state.q_d), np.asarray(state.dq_d), np.asarray(state.ddq_d))
        command = self.pf.JointPositions(self.generator.step(elapsed_s, reported).tolist())
        ended = finish and self.generator.at_rest()
        if ended:
            command.motion_finished = True
        self.control.writeOnce(command)
        wall_ms = ((arrived - start) * 1e3, (time.perf_counter() - arrived) * 1e3)
        self.trace.record(state, elapsed_s * 1e3, wall_ms, self.generator)
        self._publish(state)
        return ended


def _prioritise_loop() -> str:
    """Give this (child) process what a 1 kHz loop needs on a non-realtime kernel, best effort.

    libfranka raises the control thread to realtime priority itself only with
    ``RealtimeConfig.kEnforce``; with ``kIgnore`` a late cycle (the scheduler, a garbage
    collection) makes the robot extrapolate, and the next command can trip its discontinuity
    reflex. So: ``SCHED_FIFO`` priority 80 where allowed (root, CAP_SYS_NICE), else the lowest nice
    value allowed, and no cyclic garbage collection in the loop (it allocates no reference cycles).

    Returns:
        What was set, for the log.
    """
    gc.freeze()
    gc.disable()
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(80))
        return "SCHED_FIFO 80"
    except (AttributeError, OSError):
        pass
    try:
        os.setpriority(os.PRIO_PROCESS, 0, -10)
        return "nice -10"
    except OSError:
        return "normal priority (no permission to raise it)"


def _serve(config: FrankaArmConfig, conn: Any, shared: Any, target: Any) -> None:
    """The child process: run :class:`_ChildLoop` until the parent says stop, then brake to rest."""
    pf = _import_pylibfranka()
    if config.realtime == "ignore":
        logger.info("Franka control loop: %s", _prioritise_loop())
    try:
        _, control = _start_control(pf, config)
        loop = _ChildLoop(pf, control, config, shared, target)
    except (ConnectionError, pf.FrankaException, RuntimeError) as err:
        conn.send(("error", str(err)))
        return
    conn.send(("ready", ""))
    finish = False
    try:
        while not loop.cycle(finish):
            if not finish and conn.poll():
                finish = conn.recv()[0] == "stop"
        conn.send(("stopped", ""))
        if config.trace_path is not None:
            np.save(config.trace_path, loop.trace.last())
    except Exception as err:  # noqa: BLE001 - reported to the parent, which raises it
        if config.trace_path is not None:
            np.save(config.trace_path, loop.trace.last())
        conn.send(("error", f"control loop stopped: {err}\nlast cycles:\n{loop.trace.describe()}"))


class FrankaArm:
    """A Franka FR3 over libfranka (see the module docstring); a context manager.

    Args:
        config: address, realtime mode, motion limits.

    Attributes:
        states_read: robot states read so far (by the child process).
        late_cycles: robot states that came more than 1.5 ms after the previous one (the loop
            missed a cycle; the generator then advanced by the robot time that passed).
    """

    def __init__(self, config: FrankaArmConfig | None = None) -> None:
        self.config = config or FrankaArmConfig()
        _import_pylibfranka()  # fail early, in this process, when it is missing
        self._ctx = mp.get_context("spawn")
        self._shared = self._ctx.Array("d", _SHARED_SIZE)
        self._target = self._ctx.Array("d", _TARGET_SIZE)
        self._conn: Any = None
        self._process: Any = None
        self._error: str | None = None
        self._limits = self.config.motion.limits
        self._q_min = np.asarray(self._limits.q_min)
        self._q_max = np.asarray(self._limits.q_max)
        #: It stops as its motion generator moves (0.5x velocity and acceleration, 0.1x jerk by
        #: default), is already at its start for real (no settle) and is position-controlled.
        self.capabilities = ArmCapabilities(
            stop=self.config.motion.motion_limits, settles=False, plans_from_command=True, brakes_itself=True
        )

    @property
    def states_read(self) -> int:
        """Robot states read so far."""
        with self._shared.get_lock():
            return int(self._shared[_COUNT])

    @property
    def resynced_values(self) -> int:
        """Joint values the motion generator took from the robot's reported commanded state.

        One per q, qd or qdd of one joint, where the robot had applied something else than the
        generator's command (a late command dropped, a cycle extrapolated;
        :meth:`JointMotionGenerator.resync`).
        """
        with self._shared.get_lock():
            return int(self._shared[_RESYNCED])

    @property
    def late_cycles(self) -> int:
        """Robot states that came more than 1.5 ms after the previous one."""
        with self._shared.get_lock():
            return int(self._shared[_LATE])

    def connect(self) -> FrankaArm:
        """Start the arm's process, joint-position control and the 1 kHz loop (returns self).

        Raises:
            ConnectionError: when the robot cannot be reached or control cannot start.
        """
        self._conn, child = self._ctx.Pipe()
        self._process = self._ctx.Process(
            target=_serve,
            args=(self.config, child, self._shared, self._target),
            name="franka-arm",
            daemon=True,
        )
        self._process.start()
        timeout = self.config.state_timeout_s + 30.0  # the child imports libfranka first
        if not self._conn.poll(timeout):
            self.close()
            raise ConnectionError(f"Franka at {self.config.host}: no answer in {timeout:.0f} s")
        kind, message = self._conn.recv()
        if kind != "ready":
            self.close()
            raise ConnectionError(message)
        logger.info("Franka at %s: joint-position control started", self.config.host)
        return self

    def _check(self) -> None:
        if self._conn is not None and self._error is None and self._conn.poll():
            kind, message = self._conn.recv()
            if kind == "error":
                self._error = message
        if self._error is not None:
            raise RuntimeError(f"Franka at {self.config.host}: {self._error}")
        if self._process is None:
            raise RuntimeError("FrankaArm is not connected (call connect())")

    def _values(self) -> np.ndarray:
        with self._shared.get_lock():
            return np.array(self._shared[:], dtype=np.float64)

    def state(self) -> ArmState:
        """The newest measured state (``q`` rad, ``qd`` rad/s, ``(7,)`` each; robot time in s)."""
        self._check()
        values = self._values()
        return ArmState(time_s=float(values[0]), q=values[1 : 1 + _N], qd=values[1 + _N : 1 + 2 * _N])

    def commanded(self) -> np.ndarray:
        """The newest joint-position command ``(7,)`` rad the motion generator sent."""
        self._check()
        return self._values()[1 + 2 * _N : 1 + 3 * _N]

    def _send(self, brake: bool, q: np.ndarray) -> None:
        self._check()
        with self._target.get_lock():
            self._target[1] = 1.0 if brake else 0.0
            self._target[2:] = q.tolist()
            self._target[0] = self._target[0] + 1.0

    def command(self, q_target: np.ndarray, acceleration: np.ndarray | None = None) -> None:
        """Set a ``(7,)`` joint-position target in rad; the motion generator moves toward it.

        ``acceleration`` is ignored: the motion generator shapes the motion within the limits.

        Raises:
            ValueError: for a wrong shape, a non-finite value or a target outside the joint limits.
            RuntimeError: when the control loop failed (the robot's reason) or is not connected.
        """
        q = np.asarray(q_target, dtype=np.float64)
        if q.shape != (NUM_JOINTS,):
            raise ValueError(f"q_target must be ({NUM_JOINTS},) rad (got shape {q.shape})")
        if not np.isfinite(q).all():
            raise ValueError(f"q_target must be finite (got {q.tolist()})")
        outside = np.flatnonzero((q < self._q_min) | (q > self._q_max))
        if outside.size:
            j = int(outside[0])
            raise ValueError(
                f"q_target[{j}] = {q[j]:.4f} rad is outside the limits [{self._q_min[j]}, {self._q_max[j]}]"
            )
        self._send(False, q)

    def brake(self) -> ArmState:
        """Decelerate to a stop within the motion limits and hold there (until the next target).

        The safety watchdog's stop (``capabilities.brakes_itself``): the 1 kHz generator stops
        from its own commanded state, along :attr:`capabilities`'s ``stop`` limits.

        Returns:
            the commanded state the stop starts from (``q`` rad, ``qd`` rad/s, ``qdd`` rad/s^2,
            the newest the generator published; robot time s).
        """
        values = self._values()
        self._send(True, np.zeros(NUM_JOINTS))
        rates = values[_COMMANDED_RATES : _COMMANDED_RATES + 2 * _N]
        q = values[1 + 2 * _N : 1 + 3 * _N]
        return ArmState(time_s=float(values[0]), q=q, qd=rates[:_N], qdd=rates[_N:])

    def close(self) -> None:
        """Brake to rest, end the motion and stop the arm's process (idempotent)."""
        if self._process is not None:
            try:
                self._conn.send(("stop", None))
                if self._conn.poll(self.config.stop_timeout_s):
                    kind, message = self._conn.recv()
                    if kind == "error":
                        logger.warning("Franka at %s: %s", self.config.host, message)
            except (OSError, ValueError, EOFError):  # the child is gone already
                pass
            self._process.join(timeout=5.0)
            if self._process.is_alive():
                self._process.terminate()
                self._process.join(timeout=2.0)
            self._process = None
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def __enter__(self) -> FrankaArm:
        return self.connect()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def wait_until(self, q_target: np.ndarray, tolerance_rad: float, timeout_s: float) -> bool:
        """Block until every joint is within ``tolerance_rad`` of ``q_target`` (True) or the timeout passes.

        Args:
            q_target: ``(7,)`` joint positions in rad.
            tolerance_rad: largest per-joint distance in rad that counts as reached.
            timeout_s: how long to wait, seconds.
        """
        deadline = time.monotonic() + timeout_s
        goal = np.asarray(q_target, dtype=np.float64)
        while time.monotonic() < deadline:
            if np.abs(self.state().q - goal).max() <= tolerance_rad:
                return True
            time.sleep(0.01)
        return False
