"""Per-task ``C_max(phi)``: how much cost a context's future can induce (our approximation).

The paper defines the transition distribution ``P_T(phi) ∝ P(phi) 1[C_max(phi) >= delta]`` with
``C_max`` "the maximum cost of a robot trajectory that a given context can induce, which we compute
from collected data", without publishing ``C_max`` for each task. These are small, documented
stand-ins that rank windows by what the task cost reacts to in the recorded future:

* **reactive stirring**: ``max_t max_wrist sigmoid((eps - d_t) / tau)`` with ``d_t`` the horizontal
  (x-y) distance in metres from a wrist to the pot centre: near 1 when a wrist comes over the pot
  within ``eps`` (the robot must retreat, eq. 8), near 0 far from it. The pot defaults to the generated
  scene's :data:`manicast.world.POT_CENTER`; other data must give theirs. Only windows of
  the reaching person should be ranked (the stirrer's own wrist circles the pot all the time): see
  ``eligible`` in :func:`cost_transitions`.
* **handover**: the largest future displacement (m) of either wrist from its last observed position,
  for the window's own person (both giver and taker reach in a handover).
* **table setting**: the largest future wrist speed (m/s), from finite differences at the model rate
  (the last observed frame included), so that fast arm motion counts as a transition.

Only the ranking within a task matters: :func:`cost_transition_mask` keeps the top ``delta`` % of each
task's windows (see :func:`manicast.data.windows.cost_transition_mask`).

Each task's ``C_max`` is found by its data name in :data:`CMAX_FACTORIES` (a factory: settings ->
windows -> ``(N,)``); a new task registers its own with :func:`register_cmax` (its
:class:`~manicast.tasks.spec.TaskSpec` points at it; this module does not import the tasks).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.special import expit

from manicast import world
from manicast.data.windows import WindowSet, cost_transition_mask
from manicast.skeleton import WRIST_INDICES


@dataclass(frozen=True)
class TransitionCostConfig:
    """Settings of the cost-defined transitions.

    Attributes:
        pot_position_m: ``(x, y, z)`` of the pot in the data's world frame, metres (only x, y are used);
            None: the generated scene's pot.
        pot_radius_m: ``eps``, the horizontal wrist-pot distance in metres below which the cost is high.
        pot_softness_m: ``tau``, width in metres of the sigmoid around ``eps`` (keeps the ranking strict).
        delta_percent: percentage of each task's windows kept as transitions (the paper's ``delta``).
    """

    pot_position_m: tuple[float, float, float] | None = None
    pot_radius_m: float = 0.2
    pot_softness_m: float = 0.05
    delta_percent: float = 10.0

    def __post_init__(self) -> None:
        if self.pot_position_m is not None:
            pot = tuple(float(v) for v in self.pot_position_m)
            if len(pot) != 3 or not all(math.isfinite(v) for v in pot):
                raise ValueError(f"TransitionCostConfig.pot_position_m must be 3 finite metres (got {pot!r})")
            object.__setattr__(self, "pot_position_m", pot)
        for name in ("pot_radius_m", "pot_softness_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"TransitionCostConfig.{name} must be > 0 m (got {value!r})")
        if not 0 < self.delta_percent <= 100:
            raise ValueError(
                f"TransitionCostConfig.delta_percent must be in (0, 100] (got {self.delta_percent!r})"
            )


def stirring_cmax(
    windows: WindowSet,
    pot_position_m: tuple[float, float, float],
    radius_m: float = 0.2,
    softness_m: float = 0.05,
) -> np.ndarray:
    """``C_max`` of reactive-stirring windows: a wrist coming within ``radius_m`` of the pot.

    Args:
        windows: ``N`` windows (their recorded futures are mapped back to the world frame).
        pot_position_m: pot position in the world frame, metres (only x, y are used).
        radius_m: ``eps`` in metres.
        softness_m: sigmoid width ``tau`` in metres.

    Returns:
        ``(N,)`` float64 in ``(0, 1)``.
    """
    wrists = windows.future_world()[:, :, list(WRIST_INDICES)].astype(np.float64)  # (N, T_fut, 2, 3)
    pot_xy = np.asarray(pot_position_m, np.float64)[:2]
    distance = np.linalg.norm(wrists[..., :2] - pot_xy, axis=-1)  # (N, T_fut, 2) horizontal distance
    cost = expit((radius_m - distance) / softness_m)
    return cost.max(axis=(1, 2)) if len(windows) else np.zeros(0)


def handover_cmax(windows: WindowSet) -> np.ndarray:
    """``C_max`` of handover windows: largest future wrist displacement (m) from the last observed pose.

    Returns:
        ``(N,)`` float64 metres.
    """
    idx = list(WRIST_INDICES)
    last = windows.history[:, -1:, idx].astype(np.float64)  # (N, 1, 2, 3)
    moved = np.linalg.norm(windows.future[:, :, idx].astype(np.float64) - last, axis=-1)  # (N, T_fut, 2)
    return moved.max(axis=(1, 2)) if len(windows) else np.zeros(0)


def table_setting_cmax(windows: WindowSet) -> np.ndarray:
    """``C_max`` of table-setting windows: largest future wrist speed (m/s) at the model rate.

    Returns:
        ``(N,)`` float64 metres per second.
    """
    idx = list(WRIST_INDICES)
    path = np.concatenate([windows.history[:, -1:, idx], windows.future[:, :, idx]], axis=1).astype(
        np.float64
    )
    speed = np.linalg.norm(np.diff(path, axis=1), axis=-1) * windows.config.model_rate_hz  # (N, T_fut, 2)
    return speed.max(axis=(1, 2)) if len(windows) else np.zeros(0)


#: ``C_max`` of windows: ``(N,)`` float64 from a :class:`~manicast.data.windows.WindowSet` of ``N``.
Cmax = Callable[[WindowSet], np.ndarray]
#: A task's ``C_max`` under given settings.
CmaxFactory = Callable[[TransitionCostConfig], Cmax]


def stirring_cmax_of(config: TransitionCostConfig) -> Cmax:
    """Reactive stirring's ``C_max`` with the config's pot (default: :data:`manicast.world.POT_CENTER`)."""
    pot = config.pot_position_m if config.pot_position_m is not None else world.POT_CENTER
    return lambda w: stirring_cmax(w, pot, config.pot_radius_m, config.pot_softness_m)


def handover_cmax_of(config: TransitionCostConfig) -> Cmax:
    """Handover's ``C_max`` (no settings)."""
    return handover_cmax


def table_setting_cmax_of(config: TransitionCostConfig) -> Cmax:
    """Table setting's ``C_max`` (no settings)."""
    return table_setting_cmax


#: Data task name -> its ``C_max`` factory (CoMaD's tasks; :func:`register_cmax` adds one).
CMAX_FACTORIES: dict[str, CmaxFactory] = {
    "reactive_stirring": stirring_cmax_of,
    "handover": handover_cmax_of,
    "table_setting": table_setting_cmax_of,
}


def register_cmax(task: str, factory: CmaxFactory) -> None:
    """Register the ``C_max`` factory of a task's data name.

    Raises:
        ValueError: if ``task`` already has a different factory.
    """
    known = CMAX_FACTORIES.get(task)
    if known is not None and known is not factory:
        raise ValueError(f"register_cmax: task {task!r} already has C_max {known.__name__}")
    CMAX_FACTORIES[task] = factory


def unregister_cmax(task: str) -> None:
    """Forget the ``C_max`` of a task registered by :func:`register_cmax` (CoMaD's cannot be removed).

    Raises:
        ValueError: for one of CoMaD's tasks or an unknown task.
    """
    if task in _BUILTIN or task not in CMAX_FACTORIES:
        raise ValueError(f"unregister_cmax: {task!r} is not a registered extra task")
    del CMAX_FACTORIES[task]


_BUILTIN: frozenset[str] = frozenset(CMAX_FACTORIES)


def task_cmax(task: str, config: TransitionCostConfig) -> Cmax:
    """The ``C_max`` function of one task (its data name), under ``config``.

    Raises:
        ValueError: for a task without a registered ``C_max``.
    """
    factory = CMAX_FACTORIES.get(task)
    if factory is None:
        raise ValueError(f"transitions=cost: task: expected one of {tuple(CMAX_FACTORIES)}, found {task!r}")
    return factory(config)


def cost_transitions(
    windows: WindowSet, config: TransitionCostConfig, eligible: np.ndarray | None = None
) -> np.ndarray:
    """Cost-defined transition mask: the top ``delta`` % of each task's eligible windows by ``C_max``.

    Args:
        windows: windows of one or more tasks (``windows.task`` names each window's task).
        config: the cost settings.
        eligible: ``(N,)`` bool, windows that may be transitions (default all); the percentile is taken
            over the eligible windows of each task.

    Returns:
        ``(N,)`` bool mask.
    """
    mask = np.zeros(len(windows), dtype=bool)
    ok = np.ones(len(windows), dtype=bool) if eligible is None else np.asarray(eligible, dtype=bool)
    if ok.shape != (len(windows),):
        raise ValueError(f"eligible must have shape ({len(windows)},) (got {ok.shape})")
    for task in np.unique(windows.task[ok]):
        index = np.flatnonzero((windows.task == task) & ok)
        fn = task_cmax(str(task), config)
        mask[index] = cost_transition_mask(windows.subset(index), fn, config.delta_percent)
    return mask
