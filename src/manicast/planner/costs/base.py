"""What every cost term sees (the rollout batch) and the contract each term fulfils.

A cost term is a small class built from its own frozen config (a :class:`CostConfig`: ``weight``
first; a weight of 0 disables the term, and the rollout then skips it). The config builds its
term with :meth:`CostConfig.build` from a :class:`CostContext` (the robot's kinematics, limits,
step durations, device, the task terms). Called on a :class:`RolloutBatch` a term returns the
weighted per-step cost ``(K, H)``. Terms declare in ``requires`` what they read beyond the joint
states and the end-effector pose (``"spheres"``, ``"manipulability"``, ``"other_spheres"``,
``"human"``, ``"goal"``), so the rollout's single kinematics sweep computes only what is needed.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol, runtime_checkable

import torch


@dataclass
class RolloutBatch:
    """States of K sampled plans over H steps, and the scene they are scored in.

    Attributes:
        q: ``(K, H, D)`` joint positions after each step, radians.
        qd: ``(K, H, D)`` joint velocities, rad/s.
        qdd: ``(K, H, D)`` joint accelerations applied during each step, rad/s^2.
        durations: ``(H,)`` step durations, seconds.
        times: ``(H,)`` time of each state from now, seconds.
        ee_position: ``(K, H, 3)`` end-effector position, world frame, metres.
        ee_rotation: ``(K, H, 3, 3)`` end-effector orientation (columns: its axes in world).
        spheres: ``(K, H, S, 3)`` robot collision-sphere centres (the rollout's sphere model),
            world frame, metres.
        sphere_radii: ``(S,)`` their radii, metres.
        manipulability: ``(K, H)`` Yoshikawa manipulability of the TCP, or None unless a term
            requires ``"manipulability"``.
        other_spheres: centres ``(K, H, S', 3)`` of further sphere models, by model name (those
            of the terms that require ``"other_spheres"``).
        human: the human occupancy over the horizon (:class:`~manicast.planner.human.HumanHorizon`)
            or None when no human is known.
        goal: the end-effector goal (:class:`~manicast.planner.goal.PoseGoalTensors`) or None.
        forecast: the forecast exactly as the caller passed it to ``ArmMPC.command`` (what the
            task terms read), or None.
    """

    q: torch.Tensor
    qd: torch.Tensor
    qdd: torch.Tensor
    durations: torch.Tensor
    times: torch.Tensor
    ee_position: torch.Tensor
    ee_rotation: torch.Tensor
    spheres: torch.Tensor | None = None
    sphere_radii: torch.Tensor | None = None
    manipulability: torch.Tensor | None = None
    other_spheres: dict[str, torch.Tensor] = field(default_factory=dict)
    human: Any = None
    goal: Any = None
    forecast: Any = None

    @property
    def num_particles(self) -> int:
        """K."""
        return self.q.shape[0]

    @property
    def horizon(self) -> int:
        """H."""
        return self.q.shape[1]


class CostTerm(ABC):
    """One weighted term of the objective (eq. (7) of the paper's appendix).

    Attributes:
        name: short name used in cost breakdowns.
        requires: quantities of :class:`RolloutBatch` beyond the joint states and end-effector
            pose that this term reads: any of ``"spheres"``, ``"manipulability"``,
            ``"other_spheres"`` (then the term has a ``sphere_model``), ``"human"``, ``"goal"``.
    """

    name: ClassVar[str] = "cost"
    requires: ClassVar[frozenset[str]] = frozenset()

    def __init__(self, weight: float):
        self.weight = float(weight)

    @property
    def enabled(self) -> bool:
        """A weight of zero disables the term."""
        return self.weight != 0.0

    def active(self, batch: RolloutBatch) -> bool:
        """Whether the term applies to this batch (e.g. no human known: no human cost)."""
        return self.enabled

    def __call__(self, batch: RolloutBatch) -> torch.Tensor:
        """Weighted per-step cost ``(K, H)``."""
        return self.weight * self.forward(batch)

    @abstractmethod
    def forward(self, batch: RolloutBatch) -> torch.Tensor:
        """Unweighted per-step cost ``(K, H)``."""


@runtime_checkable
class TaskCost(Protocol):
    """A task term T(xi_R | xi_H) of the paper (stirring, handover, table setting).

    Any callable with this signature works. It receives the rollout batch, whose
    ``ee_position``/``ee_rotation`` ``(K, H, ...)``, joint states ``(K, H, D)`` and ``times``
    ``(H,)`` describe the plans, and the forecast exactly as the caller passed it to
    ``ArmMPC.command`` (None when there is none). It returns the per-step cost ``(K, H)``; the
    objective adds the sum of the task terms as its ``task`` term, weighted by alpha_t
    (:class:`~manicast.planner.costs.task.TaskTermsConfig`).

    A term may say what it reads beyond the joint states, end-effector pose and times, as a
    ``requires`` attribute like :attr:`CostTerm.requires` (see :func:`task_cost_requires`); one that
    does not is given everything a batch can carry (the fused rollout then writes the sphere
    centres, about a tenth of its step at 500 x 30).
    """

    def __call__(self, batch: RolloutBatch, forecast: Any) -> torch.Tensor:
        """Per-step task cost ``(K, H)``."""
        ...


#: What a :class:`RolloutBatch` can carry beyond the joint states, end-effector pose and times.
BATCH_EXTRAS: frozenset[str] = frozenset({"spheres", "manipulability", "other_spheres", "human", "goal"})


def task_cost_requires(cost: TaskCost) -> frozenset[str]:
    """What a task term reads of a batch: its ``requires``, or all of :data:`BATCH_EXTRAS` if it has none."""
    requires = getattr(cost, "requires", None)
    return BATCH_EXTRAS if requires is None else frozenset(requires)


@dataclass(frozen=True)
class CostContext:
    """What a cost config may need to build its term (see :meth:`CostConfig.build`).

    Attributes:
        kinematics: the rollout's robot (:class:`~manicast.robot.kinematics.FrankaKinematics`):
            its ``sphere_model`` is the one whose centres the batch carries as ``spheres``.
        limits: joint limits, each ``(D,)`` on the planner's device: ``q_min``/``q_max``
            (radians), ``v_max`` (rad/s), ``a_max`` (rad/s^2)
            (:class:`~manicast.planner.rollout.Limits`).
        durations: ``(H,)`` step durations of the horizon, seconds.
        dt: the control period, seconds.
        device: the planner's torch device.
        dtype: the planner's torch dtype.
        task_costs: the task terms given to the MPC (:class:`TaskCost`).
    """

    kinematics: Any
    limits: Any
    durations: torch.Tensor
    dt: float
    device: torch.device
    dtype: torch.dtype
    task_costs: tuple[TaskCost, ...] = ()


class CostConfig(ABC):
    """Base of every cost term's config: a frozen dataclass with a ``weight`` that builds its term.

    A subclass is a ``@dataclass(frozen=True)`` with the paper's defaults, checked in
    ``__post_init__``, registered by name with
    :func:`~manicast.planner.costs.registry.register_cost`. A weight of 0 disables the term.
    """

    weight: float

    @abstractmethod
    def build(self, context: CostContext) -> CostTerm:
        """The term of this config, named as the config is registered."""
