"""A Franka FR3 as an :class:`~manicast.runtime.interfaces.Arm`, through ``pylibfranka``.

``pylibfranka`` (PyPI, the official libfranka bindings) connects to the robot's FCI (TCP port
1337). Commands go through libfranka's asynchronous joint-position handler
(``AsyncPositionControlHandler``): each :meth:`FrankaArm.command` sets a new joint target, which
the robot's own motion generator reaches within ``max_joint_velocities``; a 50 Hz MPC can set a
target every step. The state is read continuously on the arm's own thread (``read_once`` blocks
until the next 1 kHz state packet), because a single read after an idle gap can return a stale
state; :meth:`FrankaArm.state` returns the newest one.

On a non-realtime kernel (a laptop, CI, ``franka-sim``) libfranka refuses to run unless
``RealtimeConfig.kIgnore`` is given: :attr:`FrankaArmConfig.realtime` ``= "ignore"`` (the default
here; use ``"enforce"`` on the robot's realtime PC). Tested against ``franka-sim`` (docs/live.md).
"""

from __future__ import annotations

import logging
import math
import threading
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


class FrankaArm:
    """A Franka FR3 over libfranka (see the module docstring); a context manager.

    Args:
        config: address, realtime mode, limits.

    Attributes:
        states_read: robot states read so far.
    """

    def __init__(self, config: FrankaArmConfig | None = None) -> None:
        self.config = config or FrankaArmConfig()
        self._pf = _import_pylibfranka()
        self._robot: Any = None
        self._handler: Any = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._state: ArmState | None = None
        self._state_ready = threading.Event()
        self._error: BaseException | None = None
        self.states_read = 0
        self._q_min = np.asarray(self.config.limits.q_min)
        self._q_max = np.asarray(self.config.limits.q_max)

    def connect(self) -> FrankaArm:
        """Connect, start joint-position control and the state thread (returns self).

        Raises:
            ConnectionError: when the robot cannot be reached or control cannot start.
        """
        pf = self._pf
        realtime = (
            pf.RealtimeConfig.kIgnore if self.config.realtime == "ignore" else pf.RealtimeConfig.kEnforce
        )
        try:
            self._robot = pf.Robot(self.config.host, realtime)
            handler_type = pf.AsyncPositionControlHandler
            velocities = [self.config.velocity_fraction * v for v in self.config.limits.v_max]
            result = handler_type.configure(
                self._robot, handler_type.Configuration(velocities, self.config.goal_tolerance_rad)
            )
        except (pf.FrankaException, RuntimeError) as err:  # libfranka's exceptions derive from either
            self._robot = None
            raise ConnectionError(f"cannot drive the Franka at {self.config.host}:1337: {err}") from err
        if result.error_message or result.handler is None:
            raise ConnectionError(
                f"Franka at {self.config.host}: joint-position control refused: {result.error_message}"
            )
        self._handler = result.handler
        self._stop.clear()
        self._thread = threading.Thread(target=self._read_states, name="franka-state", daemon=True)
        self._thread.start()
        if not self._state_ready.wait(self.config.state_timeout_s):
            self.close()
            raise ConnectionError(
                f"no state from the Franka at {self.config.host} in {self.config.state_timeout_s} s"
            )
        logger.info("Franka at %s: joint-position control started", self.config.host)
        return self

    def _read_states(self) -> None:
        while not self._stop.is_set():
            try:
                s = self._robot.read_once()  # blocks until the next state packet (1 kHz)
            except Exception as err:  # noqa: BLE001 - kept and raised from state()/command()
                self._error = err
                logger.error("Franka state stream stopped: %s", err)
                self._state_ready.set()
                return
            self._state = ArmState(
                time_s=float(s.time.to_sec()),
                q=np.asarray(s.q, dtype=np.float64),
                qd=np.asarray(s.dq, dtype=np.float64),
            )
            self.states_read += 1
            self._state_ready.set()

    def _check(self) -> None:
        if self._error is not None:
            raise RuntimeError(f"Franka at {self.config.host}: {self._error}") from self._error
        if self._handler is None:
            raise RuntimeError("FrankaArm is not connected (call connect())")

    def state(self) -> ArmState:
        """The newest measured state (``q`` rad, ``qd`` rad/s, ``(7,)`` each; robot time in s)."""
        self._check()
        assert self._state is not None
        return self._state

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
        target = self._pf.AsyncPositionControlHandler.JointPositionTarget(q.tolist())
        with self._lock:
            result = self._handler.set_joint_position_target(target)
        if not result.was_successful:
            raise RuntimeError(f"Franka at {self.config.host} rejected the target: {result.error_message}")

    def close(self) -> None:
        """Stop control and the state thread (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._handler is not None:
            try:
                with self._lock:
                    self._handler.stop_control()
            except Exception as err:  # noqa: BLE001 - closing must not raise
                logger.warning("Franka stop_control failed: %s", err)
            self._handler = None
        self._robot = None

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
