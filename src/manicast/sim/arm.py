"""The simulated arm: a kinematic Franka that integrates commanded accelerations under its limits.

The closed loop has no dynamics simulator: like the paper's real arm, which tracks the planner's
joint commands closely, the simulated arm applies each command's acceleration for one control
period with the same exact, limit-respecting integrator the planner uses for its own command
(:func:`manicast.planner.rollout.limited_step`), so position, velocity and acceleration stay within
the FR3 limits whatever the command says. :func:`solve_ik` finds the joint configuration an
episode starts from (damped least squares on the position and the tool axis).
"""

from __future__ import annotations

import logging
import threading

import numpy as np
import torch

from manicast.planner.rollout import Limits, limited_step
from manicast.robot.config import NUM_JOINTS, FrankaConfig
from manicast.robot.kinematics import FrankaKinematics
from manicast.robot.spheres import FRANKA_SPHERES
from manicast.runtime.interfaces import ArmCapabilities, ArmState

logger = logging.getLogger(__name__)


class KinematicArm:
    """Joint state ``(q, qd, qdd)`` of a simulated FR3, advanced one control period at a time.

    An :class:`~manicast.runtime.interfaces.Arm`: :meth:`command` applies the planner's acceleration
    (or, without one, the acceleration whose semi-implicit Euler step reaches the target) and
    advances the arm's clock by ``dt``.

    Thread-safe: in a live run the MPC thread and the safety watchdog's thread (braking a silent
    planner) may both command it; each :meth:`command`, :meth:`apply`, :meth:`reset` and
    :meth:`state` runs whole under one lock, so two commands never interleave (each one
    integrates from the state the other left) and a state read is never half updated.

    Args:
        robot: base placement and limits.
        dt: control period, seconds.
    """

    def __init__(self, robot: FrankaConfig, dt: float) -> None:
        if not dt > 0:
            raise ValueError(f"KinematicArm: dt must be > 0 s (got {dt!r})")
        self.robot = robot
        self.dt = float(dt)
        #: It stops within the limits it integrates under (the FR3 datasheet's); it settles.
        self.capabilities = ArmCapabilities(stop=robot.limits, settles=True, plans_from_command=False)
        self.kinematics = FrankaKinematics(robot, spheres=FRANKA_SPHERES, dtype=torch.float64)
        lim = self.kinematics.limits
        self._limits = Limits(lim.q_min, lim.q_max, lim.v_max, lim.a_max)
        self._lock = threading.RLock()
        self.time_s = 0.0
        self.reset(np.asarray(robot.rest_pose, dtype=np.float64))

    def reset(self, q: np.ndarray) -> None:
        """Place the arm at rest at ``q (D,)`` radians (clamped into the position limits)."""
        q = np.asarray(q, dtype=np.float64).reshape(NUM_JOINTS)
        lim = self.robot.limits
        with self._lock:
            self.time_s = 0.0
            self.q = np.clip(q, lim.q_min, lim.q_max)
            self.qd = np.zeros(NUM_JOINTS)
            self.qdd = np.zeros(NUM_JOINTS)

    def apply(self, acceleration: np.ndarray) -> None:
        """Apply a commanded acceleration ``(D,)`` rad/s^2 for ``dt`` under every limit."""
        a = np.asarray(acceleration, dtype=np.float64).reshape(NUM_JOINTS)
        if not np.isfinite(a).all():
            raise ValueError(f"KinematicArm.apply: acceleration must be finite (got {a.tolist()})")
        with self._lock:
            q, qd, qdd = limited_step(
                torch.from_numpy(self.q),
                torch.from_numpy(self.qd),
                torch.from_numpy(a),
                self.dt,
                self._limits,
            )
            self.q, self.qd, self.qdd = q.numpy(), qd.numpy(), qdd.numpy()
            self.time_s += self.dt

    def state(self) -> ArmState:
        """The arm's state: ``q`` rad, ``qd`` rad/s, ``qdd`` rad/s^2 (``(D,)`` copies), its clock in s."""
        with self._lock:
            return ArmState(self.time_s, self.q.copy(), self.qd.copy(), self.qdd.copy())

    def command(self, q_target: np.ndarray, acceleration: np.ndarray | None = None) -> None:
        """Move for one period: apply ``acceleration (D,)`` rad/s^2, or the one reaching ``q_target (D,)``."""
        with self._lock:  # the target's acceleration is from the state this command moves from
            if acceleration is None:
                target = np.asarray(q_target, dtype=np.float64).reshape(NUM_JOINTS)
                acceleration = (target - self.q - self.qd * self.dt) / self.dt**2  # semi-implicit Euler
            self.apply(acceleration)

    def close(self) -> None:
        """Nothing to release (the :class:`~manicast.runtime.interfaces.Arm` protocol)."""

    def end_effector(self, q: np.ndarray | None = None) -> np.ndarray:
        """Tool centre point ``(3,)`` world metres at ``q`` (default: the current joints)."""
        joints = np.asarray(self.q if q is None else q, dtype=np.float64).reshape(-1)
        return self.kinematics.tcp_host(joints)[0]

    def spheres(self, q: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Collision sphere centres ``(S, 3)`` and radii ``(S,)`` in metres (fine model)."""
        qt = torch.from_numpy(np.asarray(self.q if q is None else q, dtype=np.float64)).reshape(1, -1)
        centres = self.kinematics.forward(qt).spheres[0].numpy()
        return centres, self.kinematics.sphere_radii.numpy()

    def links(self, q: np.ndarray) -> np.ndarray:
        """Origins ``(L, 3)`` of every link frame at ``q``, metres (for drawing the arm)."""
        qt = torch.from_numpy(np.asarray(q, dtype=np.float64)).reshape(1, -1)
        fk = self.kinematics.forward(qt, with_links=True)
        assert fk.link_pos is not None
        return fk.link_pos[0].numpy()


def solve_ik(
    kinematics: FrankaKinematics,
    position: np.ndarray,
    tool_axis: np.ndarray | None,
    q0: np.ndarray,
    iterations: int = 300,
    damping: float = 0.05,
    tolerance: float = 1e-3,
) -> tuple[np.ndarray, float]:
    """Joint angles that put the tool centre at ``position`` with its z axis along ``tool_axis``.

    Damped least squares from ``q0``, clamped to the position limits at every iteration.

    Args:
        kinematics: the robot (any dtype; computed in its dtype).
        position: ``(3,)`` target, world metres.
        tool_axis: ``(3,)`` unit direction of the tool's z axis, or None for position only.
        q0: ``(D,)`` start configuration, radians.
        iterations: most iterations.
        damping: damping factor of the least squares.
        tolerance: position error (metres) at which to stop.

    Returns:
        ``(q, position_error_m)``.
    """
    dtype, device = kinematics.dtype, kinematics.device

    def tensor(values: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.asarray(values, dtype=np.float64), dtype=dtype, device=device)

    q = tensor(q0).reshape(1, NUM_JOINTS).clone()
    target = tensor(position)
    axis = None if tool_axis is None else tensor(tool_axis)
    lim = kinematics.limits
    err_pos = float("inf")
    for _ in range(iterations):
        fk = kinematics.forward(q)
        e = target - fk.ee_pos[0]
        err_pos = float(e.norm())
        jac = kinematics.jacobian(q)[0]  # (6, D)
        if axis is None:
            err = e
            j = jac[:3]
        else:
            z = fk.ee_rot[0][:, 2]
            err = torch.cat([e, 0.5 * torch.linalg.cross(z, axis)])
            j = jac
        if err_pos < tolerance and (axis is None or float(err[3:].norm()) < 1e-3):
            break
        jjt = j @ j.T + damping**2 * torch.eye(j.shape[0], dtype=dtype, device=device)
        dq = j.T @ torch.linalg.solve(jjt, err)
        q = torch.clamp(q + dq.reshape(1, -1), lim.q_min, lim.q_max)
    return q[0].cpu().numpy().astype(np.float64), err_pos
