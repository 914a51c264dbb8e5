"""Cost terms by name, and the objective's config: an ordered, read-only mapping name -> config.

Each cost module registers its config class with :func:`register_cost`; the package imports every
module of ``manicast.planner.costs`` (so a new file is all a new term needs) and
:class:`CostsConfig` maps registered names to configs. The order of a :class:`CostsConfig` is the
order in which the MPC adds the terms; :func:`default_costs` is the paper's objective, eq. (7), in
the order the planner has always summed it (a different order changes float32 sums).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Mapping
from typing import Any, TypeVar, cast

from manicast.planner.costs.base import CostConfig

C = TypeVar("C", bound=type[CostConfig])

_REGISTRY: dict[str, type[CostConfig]] = {}

#: The terms of the paper's objective in summation order (alpha_t's ``task`` last).
PAPER_COSTS: tuple[str, ...] = (
    "stop",
    "joint_bounds",
    "manipulability",
    "self_collision",
    "human_collision",
    "goal_pose",
    "joint_velocity",
    "task",
)


def register_cost(name: str) -> Callable[[C], C]:
    """Class decorator: register a frozen-dataclass :class:`CostConfig` under ``name``.

    Registering the same class again is a no-op (a module imported twice).

    Raises:
        ValueError: for a bad or taken name, or a class that is not a frozen dataclass
            subclassing :class:`CostConfig` with a ``weight`` field.
    """
    if not name.isidentifier() or name != name.lower():
        raise ValueError(f"register_cost: name {name!r}: expected a lower-case identifier")

    def decorate(cls: C) -> C:
        what = f"register_cost({name!r}): {cls.__name__}"
        params = getattr(cls, "__dataclass_params__", None)
        if not (isinstance(cls, type) and issubclass(cls, CostConfig)):
            raise ValueError(f"{what}: must subclass manicast.planner.costs.base.CostConfig")
        if params is None or not params.frozen:
            raise ValueError(f"{what}: must be a @dataclass(frozen=True)")
        if "weight" not in {f.name for f in dataclasses.fields(cast(Any, cls))}:
            raise ValueError(f"{what}: needs a 'weight' field (0 disables the term)")
        taken = _REGISTRY.get(name)
        if taken is not None and taken.__qualname__ != cls.__qualname__:
            raise ValueError(f"{what}: name taken by {taken.__module__}.{taken.__qualname__}")
        _REGISTRY[name] = cls
        return cls

    return decorate


def registered_costs() -> dict[str, type[CostConfig]]:
    """Registered name -> config class, in registration order."""
    return dict(_REGISTRY)


def cost_config_class(name: str) -> type[CostConfig]:
    """The config class registered as ``name``.

    Raises:
        KeyError: for an unknown name, naming the registered ones.
    """
    if name not in _REGISTRY:
        raise KeyError(f"unknown cost term {name!r}; registered: {sorted(_REGISTRY)}")
    return _REGISTRY[name]


class CostsConfig(dict[str, CostConfig]):
    """The MPC objective: an ordered, read-only mapping registered name -> cost config.

    Build one from a mapping or pairs (``CostsConfig({"stop": StopCostConfig()})``); derive
    others with :meth:`updated`. Iteration order is the order the terms are summed in. Checked by
    :meth:`validate` (``ArmMPCConfig`` does): every name registered, every value an instance of
    its registered class. Equal mappings hash alike; it pickles (worker processes) and
    ``dataclasses.asdict`` turns it into plain dictionaries for ``config.json``.
    """

    def __init__(self, entries: Mapping[str, Any] | Iterable[tuple[str, Any]] = ()):
        super().__init__(entries)

    def _read_only(self, *args: Any, **kwargs: Any) -> Any:
        raise TypeError("CostsConfig is read-only: build a new one (updated(), CostsConfig({...}))")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = __ior__ = _read_only

    def __hash__(self) -> int:  # type: ignore[override]
        return hash(tuple(self.items()))

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (dict(self),))

    def __repr__(self) -> str:
        return f"CostsConfig({dict.__repr__(self)})"

    def updated(self, name: str, **changes: Any) -> CostsConfig:
        """A copy with term ``name``'s fields changed (added with its defaults if absent, last).

        Raises:
            KeyError: for an unregistered name; ValueError, TypeError: from the term's config.
        """
        entry: Any = self[name] if name in self else self.default_entry(name)
        return CostsConfig({**self, name: dataclasses.replace(entry, **changes)})

    def default_entry(self, name: str) -> CostConfig:
        """The registered term ``name`` with its defaults (how an override adds a term).

        Raises:
            KeyError: for an unregistered name.
        """
        return cost_config_class(name)()

    def validate(self, owner: str = "CostsConfig") -> None:
        """Check every entry.

        Raises:
            ValueError: for an unregistered name or a value of another class than its name's.
        """
        for name, value in self.items():
            if name not in _REGISTRY:
                raise ValueError(f"{owner}[{name!r}]: unknown cost term; registered: {sorted(_REGISTRY)}")
            expected = _REGISTRY[name]
            if not isinstance(value, expected):
                got = f"{type(value).__name__}: {value!r}"
                raise ValueError(f"{owner}[{name!r}]: expected a {expected.__name__} (got {got})")


def default_costs() -> CostsConfig:
    """The paper's objective with STORM's weights: :data:`PAPER_COSTS` with their defaults."""
    return CostsConfig((name, cost_config_class(name)()) for name in PAPER_COSTS)
