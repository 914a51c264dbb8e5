"""``ArmMPC``: the user-facing planner that wires robot, rollout and controller together.

Call :meth:`ArmMPC.command` once per control step (50 Hz) with the measured joint state, the
newest human forecast and (optionally) a new end-effector goal; it returns a :class:`Command`:
the acceleration to apply for the next ``dt`` and the position and velocity it leads to, all
within the joint limits. Bad input is handled in one of two documented ways:

* a clear ``ValueError`` for input that cannot be planned with: a state or goal of the wrong
  shape or with NaN/inf, a goal out of the arm's reach, a forecast of the wrong shape;
* *hold and stop* (a braking command, ``status`` saying why) for a forecast holding NaN/inf
  (e.g. a tracking dropout) or coordinates beyond ``ArmMPCConfig.max_human_coordinate_m`` (no
  person stands 100 m away: a unit or frame error), or a step where every sampled plan scored
  non-finite;
* *stop* for a measured state outside the declared envelope: a joint beyond its position limits
  or faster than its velocity limit (beyond :data:`STATE_TOLERANCE`). No one-step command from
  such a state can satisfy every limit, so the command brakes: every joint decelerates towards
  rest at up to its acceleration limit (``|qdd'| <= a_max``), no joint speeds up
  (``|qd'| <= |qd|``), and the step is consistent (``qd' = qd + qdd' dt``, ``q' = q + qd' dt``:
  the arm never jumps). ``status`` names the joint, the value and the limit; it is never ``ok``.
  A state beyond :data:`PHYSICAL_STATE_BOUND` is no arm's state at all: a ``ValueError``.

A command never holds NaN. From a state inside the envelope every command is within all limits
(position, velocity, acceleration), and consistent whenever the state can still stop before its
position limits (see :func:`manicast.planner.rollout.limited_step`).

Example (a kinematic closed loop)::

    mpc = ArmMPC()                                   # paper defaults, GPU if present
    q, qd = np.asarray(READY_POSE), np.zeros(7)
    for step in range(steps):                        # 50 Hz
        forecast = HumanForecast(joints_world, waist_world)   # (25, 7, 3) and (3,), metres
        c = mpc.command(JointState(q, qd), forecast=forecast, goal=PoseGoal((x, y, z), quat))
        q, qd = c.position, c.velocity               # or integrate c.acceleration yourself

The goal stays set until changed (``set_goal``/``goal=``) or :meth:`ArmMPC.reset`; between calls
the plan is shifted by the number of calls since the last optimisation (1 at a steady 50 Hz).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from manicast.data.plausibility import DEFAULT_LIMITS
from manicast.device import download, resolve_device, upload
from manicast.planner.config import MPPIConfig, SamplingConfig, TimeStepConfig
from manicast.planner.costs import CostContext, CostsConfig, CostTerm, TaskCost, default_costs
from manicast.planner.fused import FusedArmRollout, fused_unavailable
from manicast.planner.goal import PoseGoal, PoseGoalTensors
from manicast.planner.human import HumanForecast, WorstOccupancy, capsules_over_horizon
from manicast.planner.mppi import MPPI, MPPIStep
from manicast.planner.rollout import ArmRollout, ArmState, Limits, limited_step
from manicast.robot.config import NUM_JOINTS, FrankaConfig
from manicast.robot.human_model import HumanBodyConfig, HumanCapsules
from manicast.robot.kinematics import FrankaKinematics
from manicast.robot.spheres import SPHERE_MODELS

logger = logging.getLogger(__name__)

#: Farthest the TCP gets from the shoulder (joint 2 axis) of a Franka arm, metres, rounded up.
FRANKA_REACH: float = 0.96
#: Height of the shoulder above the base, metres (the first DH ``d``).
SHOULDER_HEIGHT: float = 0.333
#: A measured state this far beyond a position (rad) or velocity (rad/s) limit still counts as
#: inside: the float32 rounding of a state clamped onto its limit.
STATE_TOLERANCE: float = 1e-4
#: Rollout implementations of :attr:`ArmMPCConfig.rollout`.
ROLLOUT_BACKENDS: tuple[str, ...] = ("auto", "fused", "torch")
#: Data movement modes of :attr:`ArmMPCConfig.transfers`.
TRANSFER_MODES: tuple[str, ...] = ("auto", "packed", "direct")
#: Largest |position| (rad) or |velocity| (rad/s) accepted as a joint state at all; beyond it the
#: input is garbage (a unit error, uninitialised memory), a ``ValueError``.
PHYSICAL_STATE_BOUND: float = 1e3


@dataclass(frozen=True)
class ArmMPCConfig:
    """Everything the arm MPC needs, with the paper's defaults.

    Attributes:
        mppi: the controller (500 particles, horizon 30, ...).
        sampling: noise (Halton B-spline knots, ...).
        time: step durations (dt 0.02 s; optional growing step).
        costs: the cost terms of eq. (7), registered name -> config, in summation order
            (:func:`~manicast.planner.costs.default_costs`; a plain dict is accepted and frozen).
        robot: the arm's placement and limits.
        human_spheres: the rollout's sphere model, the one the human-collision term measures
            (``"coarse"``: 16 spheres).
        body: capsule radii of the human model.
        acceleration_scale: sampled accelerations span this share of the acceleration limits
            (0.2: +-2 rad/s^2 of the FR3's 10; a hold-and-stop command brakes at the full limit).
        max_human_coordinate_m: a forecast (or occupancy) coordinate beyond this, metres, is a
            hold-and-stop (100: the data readers' plausibility limit, the same constant, which the
            forecasters also refuse histories beyond).
        device: ``"auto"`` (GPU if present), ``"cpu"`` or ``"cuda"``.
        dtype: ``"float32"`` or ``"float64"``.
        rollout: how the rollout runs (one of :data:`ROLLOUT_BACKENDS`): ``"fused"`` (the numba
            kernels of :class:`~manicast.planner.fused.FusedArmRollout`: CPU, float32, numba
            installed), ``"torch"`` (:class:`~manicast.planner.rollout.ArmRollout`, the
            reference; any device) or ``"auto"`` (fused where it can run, else torch).
        rollout_threads: threads the fused rollout splits a step's kinematics and costs over (by
            ranges of horizon steps; bit for bit the results of 1, see
            :class:`~manicast.planner.fused.FusedArmRollout`). 1 (default): the calling thread
            alone. The torch rollout ignores it (its threads are torch's).
        transfers: how a planning step moves data (one of :data:`TRANSFER_MODES`): ``"packed"``
            (one upload of the state and scene, one download of the command; everything between
            stays on the device, with no host synchronisation), ``"direct"`` (tensors move where
            they are needed) or ``"auto"`` (packed on a GPU, direct on the CPU, where moving is
            free).
    """

    mppi: MPPIConfig = field(default_factory=MPPIConfig)
    sampling: SamplingConfig = field(default_factory=SamplingConfig)
    time: TimeStepConfig = field(default_factory=TimeStepConfig)
    costs: CostsConfig = field(default_factory=default_costs)
    robot: FrankaConfig = field(default_factory=FrankaConfig)
    human_spheres: str = "coarse"
    body: HumanBodyConfig = field(default_factory=HumanBodyConfig)
    acceleration_scale: float = 0.2
    max_human_coordinate_m: float = DEFAULT_LIMITS.max_abs_position_m
    device: str = "auto"
    dtype: str = "float32"
    rollout: str = "auto"
    rollout_threads: int = 1
    transfers: str = "auto"

    def __post_init__(self) -> None:
        if not isinstance(self.costs, CostsConfig):
            object.__setattr__(self, "costs", CostsConfig(self.costs))
        self.costs.validate("ArmMPCConfig.costs")
        if self.human_spheres not in SPHERE_MODELS:
            raise ValueError(
                f"ArmMPCConfig.human_spheres={self.human_spheres!r}: expected one of {sorted(SPHERE_MODELS)}"
            )
        if not 0.0 < self.acceleration_scale <= 1.0:
            raise ValueError(
                f"ArmMPCConfig.acceleration_scale={self.acceleration_scale!r}: must lie in (0, 1]"
            )
        if not self.max_human_coordinate_m > 0:
            raise ValueError(
                f"ArmMPCConfig.max_human_coordinate_m={self.max_human_coordinate_m!r}: must be > 0"
            )
        if self.dtype not in ("float32", "float64"):
            raise ValueError(f"ArmMPCConfig.dtype={self.dtype!r}: expected 'float32' or 'float64'")
        if self.transfers not in TRANSFER_MODES:
            raise ValueError(f"ArmMPCConfig.transfers={self.transfers!r}: expected one of {TRANSFER_MODES}")
        if self.rollout not in ROLLOUT_BACKENDS:
            raise ValueError(f"ArmMPCConfig.rollout={self.rollout!r}: expected one of {ROLLOUT_BACKENDS}")
        threads = self.rollout_threads
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ValueError(f"ArmMPCConfig.rollout_threads={threads!r}: must be a positive int")


@dataclass(frozen=True)
class JointState:
    """A measured arm state (each ``(D,)``): radians, rad/s, rad/s^2 (acceleration optional)."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray | None = None


@dataclass(frozen=True)
class Command:
    """What the arm should do over the next control period.

    Attributes:
        acceleration: ``(D,)`` joint acceleration to apply for ``dt``, rad/s^2.
        velocity: ``(D,)`` joint velocity after ``dt``, rad/s.
        position: ``(D,)`` joint position after ``dt``, radians.
        dt: the control period, seconds.
        status: ``"ok"``, or ``"stop: <reason>"`` for a hold-and-stop command.
        cost: discounted cost of the best sampled plan (nan when stopped).
        cost_terms: that cost split by term (``"stop"``, ``"human_collision"``, ``"task"``, ...);
            empty when stopped.
        plan: ``(H, D)`` joint positions of the planned (mean) sequence, radians.
        plan_ee: ``(H, 3)`` its end-effector positions, world frame, metres.
        plan_times: ``(H,)`` time of each plan state from now, seconds.
    """

    acceleration: np.ndarray
    velocity: np.ndarray
    position: np.ndarray
    dt: float
    status: str
    cost: float
    cost_terms: dict[str, float]
    plan: np.ndarray
    plan_ee: np.ndarray
    plan_times: np.ndarray

    @property
    def stopped(self) -> bool:
        """True for a hold-and-stop command."""
        return self.status != "ok"


Forecast = HumanForecast | WorstOccupancy | HumanCapsules


class ArmMPC:
    """STORM-style MPPI for a Franka Research 3 around a forecast human.

    Args:
        config: planner options (paper defaults).
        task_costs: task terms ``T(xi_R | xi_H)`` (see :class:`~manicast.planner.costs.TaskCost`),
            added by the ``task`` term of ``config.costs`` (weight alpha_t).
    """

    def __init__(
        self,
        config: ArmMPCConfig | None = None,
        task_costs: Sequence[TaskCost] = (),
    ):
        self.config = config = config if config is not None else ArmMPCConfig()
        self.device = resolve_device(config.device)
        self.dtype = torch.float32 if config.dtype == "float32" else torch.float64
        self.kinematics = FrankaKinematics(
            config.robot,
            spheres=SPHERE_MODELS[config.human_spheres],
            device=self.device,
            dtype=self.dtype,
        )
        lim = self.kinematics.limits
        self.limits = Limits(lim.q_min, lim.q_max, lim.v_max, lim.a_max)
        self._limits_np = tuple(
            t.detach().cpu().numpy().astype(np.float64) for t in (lim.q_min, lim.q_max, lim.v_max)
        )
        self.dt = float(config.time.dt)
        durations = config.time.durations(config.mppi.horizon)
        self.durations = torch.as_tensor(durations, dtype=self.dtype, device=self.device)
        #: ``(H,)`` time of each plan state from now, seconds, on the host, in the planner's dtype
        #: (the rollout's ``times``; what the human's capsules are interpolated at).
        self._times_np = torch.cumsum(self.durations.cpu(), dim=0).numpy()
        #: Whether a planning step moves its inputs and results in one copy each (``transfers``).
        self.packed = config.transfers == "packed" or (
            config.transfers == "auto" and self.device.type != "cpu"
        )
        self.rollout = self._build_rollout(self._build_costs(config.costs, task_costs))
        a = config.acceleration_scale * self.limits.a_max
        self.controller = MPPI(
            config.mppi,
            -a,
            a,
            self.rollout,
            sampling=config.sampling,
            device=self.device,
            dtype=self.dtype,
        )
        base = torch.as_tensor(config.robot.base_position, dtype=self.dtype)
        up = torch.as_tensor(config.robot.base_rotation, dtype=self.dtype).reshape(3, 3)[:, 2]
        self.shoulder = (base + SHOULDER_HEIGHT * up).numpy().astype(np.float64)
        self.reset()

    def _build_rollout(self, terms: list[CostTerm]) -> ArmRollout:
        """The rollout of ``config.rollout`` (see :class:`ArmMPCConfig`).

        Raises:
            ValueError: ``"fused"`` asked for where it cannot run (the message says why).
        """
        args = (self.kinematics, self.limits, self.durations, terms)
        choice = self.config.rollout
        if choice == "torch":
            return ArmRollout(*args)
        why = fused_unavailable(self.kinematics, self.device, self.dtype)
        if why is None:
            return FusedArmRollout(*args, threads=self.config.rollout_threads)
        if choice == "fused":
            raise ValueError(f"ArmMPCConfig.rollout='fused': {why}")
        logger.debug("ArmMPC: torch rollout (%s)", why)
        return ArmRollout(*args)

    def _build_costs(self, costs: CostsConfig, task_costs: Sequence[TaskCost]) -> list[CostTerm]:
        """Every term of ``costs``, in its order, built from what the planner knows."""
        context = CostContext(
            kinematics=self.kinematics,
            limits=self.limits,
            durations=self.durations,
            dt=self.dt,
            device=self.device,
            dtype=self.dtype,
            task_costs=tuple(task_costs),
        )
        terms = []
        for name, cost in costs.items():
            term = cost.build(context)
            if term.name != name:
                raise ValueError(
                    f"ArmMPCConfig.costs[{name!r}]: {type(cost).__name__}.build made a term named "
                    f"{term.name!r} (a term's name is the name its config is registered under)"
                )
            terms.append(term)
        return terms

    # ----------------------------------------------------------------------------- state
    def reset(self) -> None:
        """Forget the warm start and the goal (start of an episode)."""
        self.controller.reset()
        self.goal: PoseGoal | None = None
        self._steps_since_plan = 0
        self.last_step: MPPIStep | None = None

    def continue_from(self, other: ArmMPC) -> None:
        """Plan on from where ``other`` (another size of this planner) stopped, mid-run.

        Its goal, the steps since its last plan and its controller's warm start
        (:meth:`~manicast.planner.mppi.MPPI.continue_from`): the next command continues the plan
        ``other`` was following (a live run stepping down its planner size, :mod:`manicast.runtime.sizing`).
        """
        self.controller.continue_from(other.controller)
        self.goal = other.goal
        self._steps_since_plan = other._steps_since_plan
        self.last_step = None

    def set_goal(self, goal: PoseGoal | np.ndarray | Sequence[float] | None) -> None:
        """Set (or with None clear) the end-effector goal used until the next change.

        Raises:
            ValueError: for a goal of the wrong shape, with NaN/inf, or out of the arm's reach.
        """
        if goal is None:
            self.goal = None
            return
        goal = PoseGoal.from_array(goal)
        reach = float(np.linalg.norm(np.asarray(goal.position) - self.shoulder))
        if reach > FRANKA_REACH:
            raise ValueError(
                f"goal.position={list(goal.position)}: out of reach, {reach:.3f} m from the "
                f"shoulder at {self.shoulder.round(3).tolist()} (the arm reaches {FRANKA_REACH} m)"
            )
        self.goal = goal

    # ----------------------------------------------------------------------------- inputs
    def _state(self, state: Any) -> ArmState:
        q, qd, qdd = (
            torch.as_tensor(a, dtype=self.dtype, device=self.device) for a in self._state_arrays(state)
        )
        return ArmState(q, qd, qdd)

    def _state_arrays(self, state: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The checked state as float64 arrays ``(D,)``: positions, velocities, accelerations."""
        if isinstance(state, JointState):
            parts = [state.position, state.velocity, state.acceleration]
        elif hasattr(state, "q") and hasattr(state, "qd"):
            parts = [state.q, state.qd, getattr(state, "qdd", None)]
        else:
            try:
                arr = np.asarray(state, dtype=np.float64)
            except (TypeError, ValueError):
                arr = np.empty((0,))
            if arr.ndim != 2 or arr.shape[0] not in (2, 3):
                raise ValueError(
                    f"state: expected a JointState or a (2 or 3, {NUM_JOINTS}) array of "
                    f"positions, velocities[, accelerations] (got {type(state).__name__} of "
                    f"shape {arr.shape})"
                )
            parts = [arr[0], arr[1], arr[2] if arr.shape[0] == 3 else None]
        names = ("position", "velocity", "acceleration")
        out = []
        for name, part in zip(names, parts, strict=True):
            if part is None:
                out.append(np.zeros(NUM_JOINTS))
                continue
            try:
                arr = np.asarray(
                    part.detach().cpu() if isinstance(part, torch.Tensor) else part, dtype=np.float64
                )
            except (TypeError, ValueError) as err:
                raise ValueError(
                    f"state.{name}: expected {NUM_JOINTS} numbers (got {type(part).__name__}: {err})"
                ) from None
            if arr.shape != (NUM_JOINTS,):
                raise ValueError(f"state.{name}: expected shape ({NUM_JOINTS},) (got {arr.shape})")
            if not np.all(np.isfinite(arr)):
                bad = int(np.argmax(~np.isfinite(arr)))
                raise ValueError(f"state.{name}[{bad}] = {arr[bad]!r}: not finite")
            if np.any(np.abs(arr) > PHYSICAL_STATE_BOUND):
                bad = int(np.argmax(np.abs(arr)))
                raise ValueError(
                    f"state.{name}[{bad}] = {arr[bad]!r}: not a joint state (|value| > "
                    f"{PHYSICAL_STATE_BOUND:g}; check units: radians, rad/s, rad/s^2)"
                )
            out.append(arr)
        return out[0], out[1], out[2]

    @staticmethod
    def _forecast(forecast: Any) -> Forecast | None:
        if forecast is None or isinstance(forecast, HumanForecast | WorstOccupancy | HumanCapsules):
            return forecast
        if isinstance(forecast, tuple) and len(forecast) == 2:
            return HumanForecast(forecast[0], forecast[1])
        raise ValueError(
            "forecast: expected None, a HumanForecast, a WorstOccupancy, HumanCapsules or a "
            f"(joints (T_fut, 7, 3), waist (3,)) tuple (got {type(forecast).__name__})"
        )

    # ----------------------------------------------------------------------------- control
    def command(
        self,
        state: JointState | np.ndarray,
        forecast: Forecast | tuple[np.ndarray, np.ndarray] | None = None,
        goal: PoseGoal | np.ndarray | Sequence[float] | None = None,
    ) -> Command:
        """Plan from ``state`` and return the command for the next ``dt``.

        Args:
            state: measured joint state: a :class:`JointState`, an object with ``q``/``qd``
                (``qdd``) attributes, or a ``(2 or 3, D)`` array (radians, rad/s, rad/s^2).
            forecast: the newest human forecast (world frame), a WORST occupancy, or None (no
                human known).
            goal: a new end-effector goal (kept for later calls); None keeps the current one.

        Returns:
            The :class:`Command`, within the joint limits.

        Raises:
            ValueError: bad state (wrong shape, NaN/inf, beyond :data:`PHYSICAL_STATE_BOUND`),
                goal or forecast shape, or a goal out of reach (see the module docstring). A
                state outside the joint limits is a stop command, not an error.
        """
        arrays = self._state_arrays(state)
        if goal is not None:
            self.set_goal(goal)
        human_input = self._forecast(forecast)
        self._steps_since_plan += 1
        outside = self._outside(arrays[0], arrays[1])
        if outside is None and self.packed:
            problem = self._forecast_problem(human_input)
            if problem is None:
                return self._plan_packed(arrays, human_input, forecast)
        arm = ArmState(*(torch.as_tensor(a, dtype=self.dtype, device=self.device) for a in arrays))
        if outside is not None:
            logger.warning("ArmMPC: stopping: state outside the joint limits (%s)", outside)
            return self._brake(arm, f"stop: state outside the joint limits ({outside})")
        if human_input is not None and not isinstance(human_input, HumanCapsules):
            problem = human_input.non_finite()
            if problem is not None:
                logger.warning("ArmMPC: holding and stopping: forecast not finite (%s)", problem)
                return self._stop(arm, f"stop: forecast not finite ({problem})")
        if human_input is not None:
            problem = self._implausible(human_input)
            if problem is not None:
                logger.warning("ArmMPC: holding and stopping: forecast implausible (%s)", problem)
                return self._stop(arm, f"stop: forecast implausible ({problem})")
        human = None
        if human_input is not None:
            human = capsules_over_horizon(
                human_input, self._times_np, self.device, self.dtype, self.config.body
            )
        goal_tensors = None if self.goal is None else self.goal.to_tensors(self.device, self.dtype)
        self.rollout.set_scene(human=human, goal=goal_tensors, forecast=forecast)
        shift = self._steps_since_plan if self.controller.num_steps > 0 else 0
        with torch.no_grad():
            step = self.controller.optimize(arm, shift_steps=shift)
        self._steps_since_plan = 0
        self.last_step = step
        if not step.updated:
            return self._stop(arm, "stop: every sampled plan scored non-finite")
        q1, qd1, qdd1 = limited_step(arm.q, arm.qd, step.actions[0], self.dt, self.limits)
        best = int(torch.argmin(step.costs))
        discount = self.controller.discount
        terms = {
            name: float((value[best] * discount).sum()) for name, value in self.rollout.last_terms.items()
        }
        return self._command(arm, q1, qd1, qdd1, step.actions, "ok", step.best_cost, terms)

    def _forecast_problem(self, human: Forecast | None) -> str | None:
        """Why ``human`` calls for a hold-and-stop (non-finite, implausible), or None."""
        if human is None:
            return None
        if not isinstance(human, HumanCapsules) and human.non_finite() is not None:
            return "non-finite"
        return self._implausible(human)

    def _plan_packed(
        self,
        arrays: tuple[np.ndarray, np.ndarray, np.ndarray],
        human_input: Forecast | None,
        forecast: Any,
    ) -> Command:
        """One planning step with one upload of its inputs and one download of its results.

        The state, the human's capsules (built on the host) and the goal travel to the device in
        one copy (:func:`~manicast.device.upload`); sampling, rollout, costs, the MPPI update, the
        limited command, the plan's kinematics and the cost breakdown stay there, with no host
        synchronisation; the command comes back in one copy (:func:`~manicast.device.download`).
        The same results as the direct path of :meth:`command` (``tests/planner``). When every
        sampled plan scored non-finite, the braking command is selected on the device.
        """
        parts: list[Any] = list(arrays)
        caps = None
        if human_input is not None:
            caps = capsules_over_horizon(
                human_input, self._times_np, torch.device("cpu"), self.dtype, self.config.body
            )
            parts += [caps.a.numpy(), caps.b.numpy(), caps.radii.numpy()]
        goal = self.goal
        rotation = None if goal is None else goal.rotation
        if goal is not None:
            parts.append(np.asarray(goal.position, dtype=np.float64))
            if rotation is not None:
                parts.append(rotation)
        dev = upload(parts, self.device, self.dtype)
        arm = ArmState(dev[0], dev[1], dev[2])
        human = None if caps is None else caps.moved(dev[3], dev[4], dev[5])
        goal_tensors = None
        if goal is not None:
            i = 3 if caps is None else 6
            goal_tensors = PoseGoalTensors(dev[i], None if rotation is None else dev[i + 1])
        self.rollout.set_scene(human=human, goal=goal_tensors, forecast=forecast)
        shift = self._steps_since_plan if self.controller.num_steps > 0 else 0
        with torch.no_grad():
            step = self.controller.optimize_tensors(arm, shift_steps=shift)
            self._steps_since_plan = 0
            planned = limited_step(arm.q, arm.qd, step.actions[0], self.dt, self.limits)
            braking = limited_step(arm.q, arm.qd, -arm.qd / self.dt, self.dt, self.limits)
            ok = step.updated
            q1, qd1, qdd1 = (torch.where(ok, a, b) for a, b in zip(planned, braking, strict=True))
            hold = torch.zeros_like(step.actions)
            hold[0] = braking[2]
            actions = torch.where(ok, step.actions, hold)
            plan_q, plan_ee = self._plan_of(arm, actions)
            discount = self.controller.discount
            names = list(self.rollout.last_terms)
            terms = [
                (v.index_select(0, step.best.reshape(1))[0] * discount).sum()
                for v in self.rollout.last_terms.values()
            ]
            host = download([qdd1, qd1, q1, plan_q, plan_ee, step.best_cost, step.mean_cost, ok, *terms])
        best_cost, mean_cost, updated = float(host[5]), float(host[6]), bool(host[7])
        self.last_step = MPPIStep(step.actions, step.best_actions, best_cost, mean_cost, step.costs, updated)
        self.controller.last = self.last_step
        if not updated:
            logger.warning("MPPI: every particle cost is non-finite; keeping the previous plan")
        return Command(
            acceleration=host[0],
            velocity=host[1],
            position=host[2],
            dt=self.dt,
            status="ok" if updated else "stop: every sampled plan scored non-finite",
            cost=best_cost if updated else float("nan"),
            cost_terms={n: float(v) for n, v in zip(names, host[8:], strict=True)} if updated else {},
            plan=host[3],
            plan_ee=host[4],
            plan_times=self._times_np.astype(np.float64),
        )

    def outside_limits(self, state: ArmState) -> str | None:
        """Where ``state`` leaves the declared envelope (a message), or None when it is inside.

        Inside means ``q_min - tol <= q <= q_max + tol`` and ``|qd| <= v_max + tol`` for every
        joint, ``tol`` = :data:`STATE_TOLERANCE`.
        """
        q = state.q.detach().cpu().numpy().astype(np.float64)
        qd = state.qd.detach().cpu().numpy().astype(np.float64)
        return self._outside(q, qd)

    def _outside(self, q: np.ndarray, qd: np.ndarray) -> str | None:
        """:meth:`outside_limits` of host arrays ``(D,)``: radians, rad/s."""
        lo, hi, vmax = self._limits_np
        below, above = q < lo - STATE_TOLERANCE, q > hi + STATE_TOLERANCE
        if below.any() or above.any():
            j = int(np.argmax(below | above))
            return f"position[{j}] = {q[j]:.6g} rad outside [{lo[j]:.4f}, {hi[j]:.4f}]"
        fast = np.abs(qd) > vmax + STATE_TOLERANCE
        if fast.any():
            j = int(np.argmax(fast))
            return f"velocity[{j}] = {qd[j]:.6g} rad/s beyond +-{vmax[j]:.4f}"
        return None

    def _implausible(self, human: Forecast) -> str | None:
        """The first coordinate of the forecast beyond ``max_human_coordinate_m``, or None."""
        bound = self.config.max_human_coordinate_m
        fields: dict[str, Any]
        if isinstance(human, HumanForecast):
            fields = {"joints": human.joints, "waist": human.waist}
        elif isinstance(human, WorstOccupancy):
            fields = {"centres": human.centres, "radii": human.radii}
        else:
            fields = {"a": human.a, "b": human.b, "radii": human.radii}
        for name, value in fields.items():
            arr = np.asarray(
                value.detach().cpu() if isinstance(value, torch.Tensor) else value, dtype=np.float64
            )
            if arr.size and not np.all(np.isfinite(arr)):
                return f"{type(human).__name__}.{name} holds NaN/inf"
            if arr.size and np.abs(arr).max() > bound:
                idx = np.unravel_index(int(np.argmax(np.abs(arr))), arr.shape)
                return (
                    f"{type(human).__name__}.{name}{list(map(int, idx))} = {arr[idx]:.6g} m, "
                    f"beyond {bound:g} m (ArmMPCConfig.max_human_coordinate_m)"
                )
        return None

    def _brake(self, arm: ArmState, status: str) -> Command:
        """Stop from a state outside the envelope: brake at up to ``a_max``, consistently, no clamping.

        Computed in float64 so that no value overflows; the plan brakes until every joint rests.
        """
        lim = self.limits
        a_max = lim.a_max.detach().cpu().double()
        q = arm.q.detach().cpu().double()
        qd = arm.qd.detach().cpu().double()
        dt = self.dt
        horizon = self.controller.horizon
        plan = torch.zeros(horizon, NUM_JOINTS, dtype=torch.float64)
        steps = self.durations.detach().cpu().double().tolist()
        first: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None
        for h in range(horizon):
            step = dt if h == 0 else steps[h]
            qdd = torch.clamp(-qd / step, -a_max, a_max)
            qd = qd + qdd * step
            q = q + qd * step
            plan[h] = q
            if h == 0:
                first = (qdd.clone(), qd.clone(), q.clone())
        assert first is not None  # horizon >= 1 (MPPIConfig)
        qdd1, qd1, q1 = first
        with torch.no_grad():
            plan_ee = self.kinematics.tcp(plan.to(self.device, self.dtype))[0]

        def out(t: torch.Tensor) -> np.ndarray:
            return t.detach().cpu().numpy().astype(np.float64)

        return Command(
            acceleration=out(qdd1),
            velocity=out(qd1),
            position=out(q1),
            dt=dt,
            status=status,
            cost=float("nan"),
            cost_terms={},
            plan=out(plan),
            plan_ee=out(plan_ee),
            plan_times=self._times_np.astype(np.float64),
        )

    def _stop(self, arm: ArmState, status: str) -> Command:
        """Hold and stop: brake every joint as hard as the limits allow."""
        brake = -arm.qd / self.dt
        q1, qd1, qdd1 = limited_step(arm.q, arm.qd, brake, self.dt, self.limits)
        hold = torch.zeros(self.controller.horizon, NUM_JOINTS, dtype=self.dtype, device=self.device)
        hold[0] = qdd1
        return self._command(arm, q1, qd1, qdd1, hold, status, float("nan"), {})

    def _plan_of(self, arm: ArmState, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Joint positions ``(H, D)`` and TCP positions ``(H, 3)`` of the plan ``actions (H, D)``."""
        if isinstance(self.rollout, FusedArmRollout):
            return self.rollout.plan(arm, actions)
        plan_q = self.rollout.integrate(arm, actions.unsqueeze(0))[0][0]
        # clamped integrals of finite actions: no check (on a GPU it would synchronise)
        return plan_q, self.kinematics.tcp(plan_q, validate=False)[0]

    def _command(
        self,
        arm: ArmState,
        q1: torch.Tensor,
        qd1: torch.Tensor,
        qdd1: torch.Tensor,
        actions: torch.Tensor,
        status: str,
        cost: float,
        cost_terms: dict[str, float],
    ) -> Command:
        with torch.no_grad():
            plan, plan_ee = self._plan_of(arm, actions)

        def out(t: torch.Tensor) -> np.ndarray:
            return t.detach().cpu().numpy().astype(np.float64)

        return Command(
            acceleration=out(qdd1),
            velocity=out(qd1),
            position=out(q1),
            dt=self.dt,
            status=status,
            cost=cost,
            cost_terms=cost_terms,
            plan=out(plan),
            plan_ee=out(plan_ee),
            plan_times=self._times_np.astype(np.float64),
        )

    # ----------------------------------------------------------------------------- helpers
    def end_effector(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TCP position ``(3,)`` (m) and rotation ``(3, 3)`` of a joint vector ``(D,)``."""
        return self.kinematics.tcp_host(np.asarray(q, dtype=np.float64).reshape(-1))
