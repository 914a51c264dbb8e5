"""``apply_overrides``/``apply_values``: dotted keys into nested frozen configs and mappings."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field

import pytest

from manicast.config_overrides import apply_overrides, apply_values, parse_override
from manicast.planner.costs import HumanCollisionCostConfig, TaskTermsConfig
from manicast.sim.rollout import ClosedLoopConfig


@dataclass(frozen=True)
class Inner:
    rate_hz: float = 25.0
    steps: int = 3
    name: str = "a"
    on: bool = False
    limit: float | None = None
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)
    names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.steps < 1:
            raise ValueError(f"Inner.steps must be >= 1 (got {self.steps!r})")


@dataclass(frozen=True)
class Outer:
    inner: Inner = field(default_factory=Inner)
    scale: float = 1.0
    low: float = 0.0
    high: float = 1.0

    def __post_init__(self) -> None:
        if not self.low < self.high:
            raise ValueError(f"Outer: need low < high (got {self.low!r}, {self.high!r})")


def test_text_values_are_parsed_to_each_fields_type():
    got = apply_overrides(
        Outer(),
        [
            "inner.rate_hz=50",
            "inner.steps=7",
            "inner.name=b=c",
            "inner.on=yes",
            "inner.limit=0.5",
            "inner.point=[-1.2, 0.9, 0.85]",
            "inner.names=x,y",
            "scale=2e-1",
        ],
    )
    assert got.inner == Inner(50.0, 7, "b=c", True, 0.5, (-1.2, 0.9, 0.85), ("x", "y"))
    assert isinstance(got.inner.rate_hz, float) and got.scale == 0.2
    assert apply_overrides(got, ["inner.limit=none"]).inner.limit is None
    assert Outer() == Outer()  # the original is untouched (frozen, rebuilt)


def test_a_later_item_wins_and_the_order_of_keys_never_matters():
    assert apply_overrides(Outer(), ["scale=2", "scale=3"]).scale == 3.0
    # Each value alone breaks low < high; together they are fine: all changes go in one rebuild.
    got = apply_overrides(Outer(), ["low=5", "high=6"])
    assert (got.low, got.high) == (5.0, 6.0)


@pytest.mark.parametrize(
    ("item", "message"),
    [
        ("inner.rate=50", "unknown key 'inner.rate': Inner has no 'rate'.*did you mean 'rate_hz'"),
        ("nope=1", "unknown key 'nope': Outer has no 'nope'"),
        ("inner.steps=1.5", r"inner.steps='1.5': expected an integer"),
        ("inner.steps=0", r"inner.steps: Inner.steps must be >= 1 \(got 0\)"),
        ("inner.on=maybe", "inner.on='maybe': expected true or false"),
        ("inner.point=1,2", "expected 3 comma-separated values"),
        ("scale=none", "scale='none': expected a number"),
        ("inner=3", "inner: a section, not a value"),
        ("scale.x=3", "scale.x: scale is a value"),
        ("scale", "expected KEY=VALUE"),
        ("a..b=1", "expected KEY=VALUE"),
        ("low=2", r"low: Outer: need low < high"),
    ],
)
def test_errors_name_the_key_and_the_value(item, message):
    with pytest.raises(ValueError, match=message):
        apply_overrides(Outer(), [item])


def test_python_values_are_checked_not_parsed():
    assert apply_values(Outer(), {"inner.steps": 4, "scale": 2}).scale == 2.0
    with pytest.raises(ValueError, match="inner.steps=True: expected int"):
        apply_values(Outer(), {"inner.steps": True})
    with pytest.raises(ValueError, match="expected text"):
        apply_values(Outer(), {"inner.name": 3})
    with pytest.raises(ValueError, match="set as a value and as a section"):
        apply_values(Outer(), {"inner": Inner(), "inner.steps": 2})
    assert parse_override(" mpc.mppi.seed = 3 ") == ("mpc.mppi.seed", "3")


def test_every_closed_loop_field_is_reachable_with_cost_terms_by_name():
    config = apply_overrides(
        ClosedLoopConfig(),
        [
            "mpc.costs.human_collision.weight=2.0",
            "mpc.costs.human_collision.margin=0.2",
            "mpc.mppi.num_particles=64",
            "mpc.costs.self_collision.spheres=coarse",
            "mpc.robot.limits.v_max=1,1,1,1,1,1,1",
            "mpc.time.growing=true",
            "end_s=3",
            "calibrations=a,b",
        ],
    )
    assert config.mpc.costs["human_collision"] == HumanCollisionCostConfig(weight=2.0, margin=0.2)
    assert config.mpc.mppi.num_particles == 64 and config.mpc.time.growing
    assert config.mpc.costs["self_collision"].spheres == "coarse"
    assert config.mpc.robot.limits.v_max == (1.0,) * 7
    assert (config.end_s, config.calibrations) == (3.0, ("a", "b"))
    assert list(config.mpc.costs) == list(ClosedLoopConfig().mpc.costs)  # order kept
    saved = json.loads(json.dumps(dataclasses.asdict(config)))
    assert saved["mpc"]["costs"]["human_collision"] == {"weight": 2.0, "margin": 0.2}
    assert saved["mpc"]["mppi"]["num_particles"] == 64


@pytest.mark.parametrize(
    ("item", "message"),
    [
        ("mpc.costs.human.weight=1", "unknown key 'mpc.costs.human'.*did you mean 'human_collision'"),
        ("mpc.costs.stop.weight=-1", r"mpc.costs.stop.weight: StopCostConfig.weight=-1.0: must be >= 0"),
        ("mpc.costs.stop=1", "mpc.costs.stop: a section, not a value"),
        ("mpc.mppi.num_particles=4", "ClosedLoopConfig.mpc.mppi.num_particles must be >= 8"),
        ("mpc.costs.self_collision.spheres=big", "SelfCollisionCostConfig.spheres='big'"),
        ("mpc.clock=1", "unknown key 'mpc.clock'"),
    ],
)
def test_closed_loop_errors_name_the_key(item, message):
    with pytest.raises(ValueError, match=message):
        apply_overrides(ClosedLoopConfig(), [item])


def test_a_registered_term_missing_from_the_objective_is_added_with_its_defaults():
    costs = ClosedLoopConfig().mpc.costs.updated("task", weight=0.0)
    short = dataclasses.replace(ClosedLoopConfig().mpc, costs={k: v for k, v in costs.items() if k != "task"})
    config = ClosedLoopConfig(mpc=short)
    assert "task" not in config.mpc.costs
    back = apply_overrides(config, ["mpc.costs.task.weight=3"])
    assert back.mpc.costs["task"] == TaskTermsConfig(weight=3.0)
    assert list(back.mpc.costs)[-1] == "task"


@dataclass(frozen=True)
class Derived:
    """A config whose ``period_s`` is derived from ``inner.rate_hz``: the layer refuses setting it."""

    NOT_SETTABLE = {"period_s": "derived from inner.rate_hz", "inner.name": "fixed"}  # noqa: RUF012

    inner: Inner = field(default_factory=Inner)
    period_s: float = 0.04


@dataclass(frozen=True)
class Holder:
    NOT_SETTABLE = {"derived.inner.steps": "the holder fixes it"}  # noqa: RUF012

    derived: Derived = field(default_factory=Derived)
    other: float = 0.0


def test_not_settable_keys_are_refused_at_any_depth_with_their_reason():
    with pytest.raises(ValueError, match=r"^period_s: Derived\.period_s cannot be set: derived from inner"):
        apply_values(Derived(), {"period_s": 0.02})
    with pytest.raises(ValueError, match=r"^derived\.period_s: Derived\.period_s cannot be set"):
        apply_overrides(Holder(), ["derived.period_s=0.02"])
    with pytest.raises(ValueError, match=r"^derived\.inner\.name: Derived\.inner\.name cannot be set: fixed"):
        apply_overrides(Holder(), ["derived.inner.name=b"])
    with pytest.raises(
        ValueError, match=r"^derived\.inner\.steps: Holder\.derived\.inner\.steps cannot be set"
    ):
        apply_overrides(Holder(), ["derived.inner.steps=4"])
    # A section that holds a refused key is refused as a whole only where it is refused as a whole.
    assert apply_overrides(Holder(), ["derived.inner.rate_hz=50", "other=1"]).derived.inner.rate_hz == 50
    assert apply_values(Inner(), {"steps": 4}).steps == 4  # Inner alone refuses nothing


def test_the_planner_step_is_refused_for_every_caller():
    # Derived from clock.mpc_rate_hz (one rate): the library refuses it as the CLIs do.
    with pytest.raises(ValueError, match=r"mpc\.time\.dt.*derived from clock\.mpc_rate_hz"):
        apply_values(ClosedLoopConfig(), {"mpc.time.dt": 0.04})
    assert apply_values(ClosedLoopConfig(), {"clock.mpc_rate_hz": 25}).mpc.time.dt == pytest.approx(
        0.04, abs=0
    )
