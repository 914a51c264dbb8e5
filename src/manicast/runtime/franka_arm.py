"""A Franka FR3 as an :class:`~manicast.runtime.interfaces.Arm`, through ``pylibfranka``.

``pylibfranka`` (PyPI, the official libfranka bindings) connects to the robot's FCI (TCP port
1337). Commands go through libfranka's asynchronous joint-position handler
(``AsyncPositionControlHandler``): each :meth:`FrankaArm.command` sets a new joint target, which
the robot's own motion generator reaches within ``max_joint_velocities``; a 50 Hz MPC can set a
target every step. The state is read continuously (``read_once`` blocks until the next 1 kHz state
packet), because a single read after an idle gap can return a stale state; :meth:`FrankaArm.state`
returns the newest one.

The connection lives in a **child process** that reads the state in a loop, publishes the newest
one in shared memory and sets the targets it receives over a pipe. ``read_once`` keeps Python's
GIL while it blocks, so a reading *thread* in the planner's process slows every torch call of the
planner: measured with franka-sim on this (shared, loaded) 2-core machine, 2,000 small torch
additions took 0.023 s alone and 16 s beside a reading thread.

On a non-realtime kernel (a laptop, CI, ``franka-sim``) libfranka refuses to run unless
``RealtimeConfig.kIgnore`` is given: :attr:`FrankaArmConfig.realtime` ``= "ignore"`` (the default
here; use ``"enforce"`` on the robot's realtime PC). Tested against ``franka-sim`` (docs/live.md).
"""

from __future__ import annotations

import logging
import math
import multiprocessing as mp
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from manicast.robot.config import NUM_JOINTS, JointLimits
from manicast.runtime.interfaces import ArmState

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class FrankaArmConfig:
    """How to reach and drive the arm.

    Attributes:
        host: the robot's (or franka-sim's) address; libfranka uses TCP port 1337.
        realtime: ``"ignore"`` (non-realtime kernel) or ``"enforce"``.
        limits: joint limits every target is checked against (FR3 datasheet).
        velocity_fraction: the handler's per-joint velocity limit, as a fraction of ``limits.v_max``.
        goal_tolerance_rad: the handler's goal tolerance in rad.
        state_timeout_s: how long :meth:`FrankaArm.connect` waits for the first state.
    """

    host: str = "127.0.0.1"
    realtime: str = "ignore"
    limits: JointLimits = field(default_factory=JointLimits)
    velocity_fraction: float = 0.5
    goal_tolerance_rad: float = 0.005
    state_timeout_s: float = 5.0

    def __post_init__(self) -> None:
        if self.realtime not in ("ignore", "enforce"):
            raise ValueError(
                f"FrankaArmConfig.realtime must be 'ignore' or 'enforce' (got {self.realtime!r})"
            )
        if not 0 < self.velocity_fraction <= 1:
            raise ValueError(
                f"FrankaArmConfig.velocity_fraction must be in (0, 1] (got {self.velocity_fraction!r})"
            )
        if not (math.isfinite(self.goal_tolerance_rad) and self.goal_tolerance_rad > 0):
            raise ValueError(
                f"FrankaArmConfig.goal_tolerance_rad must be > 0 rad (got {self.goal_tolerance_rad!r})"
            )
        if not self.state_timeout_s > 0:
            raise ValueError(f"FrankaArmConfig.state_timeout_s must be > 0 s (got {self.state_timeout_s!r})")


def _import_pylibfranka() -> Any:
    try:
        import pylibfranka
    except ImportError as err:  # pragma: no cover - depends on the environment
        raise ImportError("the Franka arm needs pylibfranka: pip install 'manicast[live]'") from err
    return pylibfranka


#: Layout of the shared state: time (s), q (7, rad), dq (7, rad/s), states read.
_STATE_SIZE = 2 + 2 * NUM_JOINTS


def _connect(pf: Any, config: FrankaArmConfig) -> tuple[Any, Any]:
    """Robot and joint-position handler (raises ConnectionError with the reason)."""
    realtime = pf.RealtimeConfig.kIgnore if config.realtime == "ignore" else pf.RealtimeConfig.kEnforce
    try:
        robot = pf.Robot(config.host, realtime)
        handler_type = pf.AsyncPositionControlHandler
        velocities = [config.velocity_fraction * v for v in config.limits.v_max]
        result = handler_type.configure(
            robot, handler_type.Configuration(velocities, config.goal_tolerance_rad)
        )
    except (pf.FrankaException, RuntimeError) as err:  # libfranka's exceptions derive from either
        raise ConnectionError(f"cannot drive the Franka at {config.host}:1337: {err}") from err
    if result.error_message or result.handler is None:
        raise ConnectionError(
            f"Franka at {config.host}: joint-position control refused: {result.error_message}"
        )
    return robot, result.handler


def _serve(config: FrankaArmConfig, conn: Any, shared: Any) -> None:
    """The child process: read states into ``shared``, set the targets that come over ``conn``."""
    pf = _import_pylibfranka()
    try:
        robot, handler = _connect(pf, config)
    except ConnectionError as err:
        conn.send(("error", str(err)))
        return
    conn.send(("ready", ""))
    count = 0
    try:
        while True:
            s = robot.read_once()  # blocks until the next state packet (1 kHz)
            count += 1
            with shared.get_lock():
                shared[0] = float(s.time.to_sec())
                shared[1 : 1 + NUM_JOINTS] = list(s.q)
                shared[1 + NUM_JOINTS : 1 + 2 * NUM_JOINTS] = list(s.dq)
                shared[_STATE_SIZE - 1] = float(count)
            if conn.poll():
                kind, value = conn.recv()
                if kind == "stop":
                    break
                target = pf.AsyncPositionControlHandler.JointPositionTarget(value)
                result = handler.set_joint_position_target(target)
                conn.send(("ok", "") if result.was_successful else ("rejected", str(result.error_message)))
    except Exception as err:  # noqa: BLE001 - reported to the parent, which raises it
        conn.send(("error", f"state stream stopped: {err}"))
    finally:
        try:
            handler.stop_control()
        except Exception as err:  # noqa: BLE001 - closing must not raise
            logger.warning("Franka stop_control failed: %s", err)


class FrankaArm:
    """A Franka FR3 over libfranka (see the module docstring); a context manager.

    Args:
        config: address, realtime mode, limits.

    Attributes:
        states_read: robot states read so far (by the child process).
    """

    def __init__(self, config: FrankaArmConfig | None = None) -> None:
        self.config = config or FrankaArmConfig()
        _import_pylibfranka()  # fail early, in this process, when it is missing
        self._ctx = mp.get_context("spawn")
        self._shared = self._ctx.Array("d", _STATE_SIZE)
        self._conn: Any = None
        self._process: Any = None
        self._error: str | None = None
        self._q_min = np.asarray(self.config.limits.q_min)
        self._q_max = np.asarray(self.config.limits.q_max)

    @property
    def states_read(self) -> int:
        """Robot states read so far."""
        with self._shared.get_lock():
            return int(self._shared[_STATE_SIZE - 1])

    def connect(self) -> FrankaArm:
        """Start the arm's process, joint-position control and the state stream (returns self).

        Raises:
            ConnectionError: when the robot cannot be reached or control cannot start.
        """
        self._conn, child = self._ctx.Pipe()
        self._process = self._ctx.Process(
            target=_serve, args=(self.config, child, self._shared), name="franka-arm", daemon=True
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
        deadline = time.monotonic() + self.config.state_timeout_s
        while self.states_read == 0:
            if time.monotonic() > deadline:
                self.close()
                raise ConnectionError(
                    f"no state from the Franka at {self.config.host} in {self.config.state_timeout_s} s"
                )
            time.sleep(0.001)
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

    def state(self) -> ArmState:
        """The newest measured state (``q`` rad, ``qd`` rad/s, ``(7,)`` each; robot time in s)."""
        self._check()
        with self._shared.get_lock():
            values = np.array(self._shared[:], dtype=np.float64)
        n = NUM_JOINTS
        return ArmState(time_s=float(values[0]), q=values[1 : 1 + n], qd=values[1 + n : 1 + 2 * n])

    def command(self, q_target: np.ndarray, acceleration: np.ndarray | None = None) -> None:
        """Set a ``(7,)`` joint-position target in rad.

        ``acceleration`` is ignored: the robot's own motion generator reaches the target.

        Raises:
            ValueError: for a wrong shape, a non-finite value or a target outside the joint limits.
            RuntimeError: when the robot rejects it or the connection failed.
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
        self._check()
        self._conn.send(("target", q.tolist()))
        if not self._conn.poll(1.0):
            raise RuntimeError(f"Franka at {self.config.host}: no answer to a target in 1 s")
        kind, message = self._conn.recv()
        if kind == "error":
            self._error = message
            self._check()
        if kind == "rejected":
            raise RuntimeError(f"Franka at {self.config.host} rejected the target: {message}")

    def close(self) -> None:
        """Stop control and the arm's process (idempotent)."""
        if self._process is not None:
            try:
                self._conn.send(("stop", None))
            except (OSError, ValueError):  # the child is gone already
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
