"""Cost terms by name: the registry, ``CostsConfig`` and the worked example of docs/adding_a_cost.md."""

from __future__ import annotations

import copy
import dataclasses
import pickle
import re
import sys
import types
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
import torch

from manicast.planner import ArmMPC, ArmMPCConfig, JointState, MPPIConfig, PoseGoal
from manicast.planner.costs import (
    PAPER_COSTS,
    CostConfig,
    CostsConfig,
    CostTerm,
    StopCostConfig,
    cost_config_class,
    default_costs,
    register_cost,
    registered_costs,
)
from manicast.robot import READY_POSE

DOC = Path(__file__).resolve().parents[2] / "docs" / "adding_a_cost.md"


@pytest.fixture(autouse=True)
def one_torch_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def small_mpc(costs: CostsConfig | None = None, task_costs=()) -> ArmMPC:
    mppi = MPPIConfig(num_particles=32, horizon=10, seed=0)
    config = ArmMPCConfig(mppi=mppi, device="cpu", **({} if costs is None else {"costs": costs}))
    return ArmMPC(config, task_costs=task_costs)


def test_the_paper_objective_is_every_term_in_its_summation_order():
    assert PAPER_COSTS == (
        "stop",
        "joint_bounds",
        "manipulability",
        "self_collision",
        "human_collision",
        "goal_pose",
        "joint_velocity",
        "task",
    )
    assert list(default_costs()) == list(PAPER_COSTS) == list(ArmMPCConfig().costs)
    assert set(PAPER_COSTS) <= set(registered_costs())
    mpc = small_mpc()
    assert [t.name for t in mpc.rollout.costs] == list(PAPER_COSTS)


def test_each_registered_config_builds_a_term_of_its_name():
    mpc = small_mpc()
    for name, cls in registered_costs().items():
        if name in PAPER_COSTS:
            assert dataclasses.is_dataclass(cls) and cls.__dataclass_params__.frozen
            assert mpc._build_costs(CostsConfig({name: cls()}), ())[0].name == name


def test_costs_config_is_read_only_hashable_and_round_trips():
    costs = default_costs()
    for mutate in (
        lambda c: c.__setitem__("stop", StopCostConfig()),
        lambda c: c.pop("stop"),
        lambda c: c.update({}),
        lambda c: c.clear(),
        lambda c: c.__delitem__("stop"),
    ):
        with pytest.raises(TypeError, match="read-only"):
            mutate(costs)
    assert hash(costs) == hash(default_costs()) and costs == default_costs()
    for back in (pickle.loads(pickle.dumps(costs)), copy.deepcopy(costs), copy.copy(costs)):
        assert back == costs and list(back) == list(costs) and isinstance(back, CostsConfig)
    as_dict = dataclasses.asdict(ArmMPCConfig())["costs"]
    assert as_dict["human_collision"] == {"weight": 5000.0, "margin": 0.1}
    assert list(as_dict) == list(PAPER_COSTS)


def test_updated_changes_one_term_and_keeps_the_order():
    costs = default_costs().updated("human_collision", weight=0.0)
    assert costs["human_collision"].weight == 0.0 and costs["human_collision"].margin == 0.1
    assert list(costs) == list(PAPER_COSTS) and default_costs()["human_collision"].weight == 5000.0
    with pytest.raises(KeyError, match="unknown cost term 'nope'"):
        costs.updated("nope", weight=1.0)
    with pytest.raises(ValueError, match="must be >= 0"):
        costs.updated("stop", weight=-1.0)


def test_a_plain_dict_is_frozen_and_checked_by_the_mpc_config():
    config = ArmMPCConfig(costs={"stop": StopCostConfig(weight=3.0)})
    assert isinstance(config.costs, CostsConfig) and config.costs["stop"].weight == 3.0
    with pytest.raises(ValueError, match=r"ArmMPCConfig.costs\['nope'\]: unknown cost term"):
        ArmMPCConfig(costs={"nope": StopCostConfig()})
    with pytest.raises(ValueError, match=r"ArmMPCConfig.costs\['goal_pose'\]: expected a GoalPoseCostConfig"):
        ArmMPCConfig(costs={"goal_pose": StopCostConfig()})
    assert cost_config_class("stop") is StopCostConfig
    with pytest.raises(KeyError, match="registered"):
        cost_config_class("nope")


def test_registration_rejects_what_cannot_be_a_cost_config():
    with pytest.raises(ValueError, match="lower-case identifier"):
        register_cost("Bad-Name")

    class NotAConfig:
        weight = 1.0

    with pytest.raises(ValueError, match="subclass"):
        register_cost("not_a_config")(NotAConfig)

    @dataclass
    class Mutable(CostConfig):
        weight: float = 1.0

        def build(self, context):
            raise NotImplementedError

    with pytest.raises(ValueError, match="frozen"):
        register_cost("mutable")(Mutable)

    @dataclass(frozen=True)
    class Weightless(CostConfig):
        scale: float = 1.0

        def build(self, context):
            raise NotImplementedError

    with pytest.raises(ValueError, match="'weight' field"):
        register_cost("weightless")(Weightless)

    @dataclass(frozen=True)
    class Impostor(CostConfig):
        weight: float = 1.0

        def build(self, context):
            raise NotImplementedError

    with pytest.raises(ValueError, match="name taken by manicast.planner.costs.stop.StopCostConfig"):
        register_cost("stop")(Impostor)
    assert cost_config_class("stop") is StopCostConfig


class _Misnamed(CostTerm):
    name: ClassVar[str] = "something_else"

    def forward(self, batch):
        return batch.qd.square().sum(-1)


@register_cost("test_misnamed")
@dataclass(frozen=True)
class _MisnamedConfig(CostConfig):
    weight: float = 1.0

    def build(self, context):
        return _Misnamed(self.weight)


def test_a_term_must_carry_the_name_its_config_is_registered_under():
    with pytest.raises(ValueError, match=r"\['test_misnamed'\]: _MisnamedConfig.build made a term named"):
        small_mpc(default_costs().updated("test_misnamed"))


def test_the_task_term_adds_the_task_costs_with_alpha_t():
    def height(batch, forecast):
        return batch.ee_position[..., 2]

    mpc = small_mpc(default_costs().updated("task", weight=2.0), task_costs=[height])
    command = mpc.command(JointState(np.asarray(READY_POSE), np.zeros(7)))
    assert command.cost_terms["task"] > 0
    off = small_mpc(default_costs().updated("task", weight=0.0), task_costs=[height])
    assert "task" not in [t.name for t in off.rollout.costs]


def _doc_example_module() -> types.ModuleType:
    """The first python block of docs/adding_a_cost.md, run as a module (it registers ``ee_floor``)."""
    text = DOC.read_text(encoding="utf-8")
    code = re.findall(r"```python\n(.*?)```", text, flags=re.S)[0]
    module = types.ModuleType("adding_a_cost_example")
    sys.modules[module.__name__] = module
    exec(compile(code, str(DOC), "exec"), module.__dict__)  # noqa: S102 (our own docs)
    return module


def _lowest_ee(mpc: ArmMPC, steps: int = 50) -> tuple[float, float, dict[str, float]]:
    """Reach for a goal 20 cm below the start: the start height and the lowest height (m)."""
    q, qd = np.asarray(READY_POSE, dtype=np.float64), np.zeros(7)
    start = mpc.end_effector(q)[0]
    goal = PoseGoal(tuple(start - np.array([0.0, 0.0, 0.2])), None)
    lowest = float("inf")
    for _ in range(steps):
        command = mpc.command(JointState(q, qd), goal=goal)
        q, qd = command.position, command.velocity
        lowest = min(lowest, float(mpc.end_effector(q)[0][2]))
    return float(start[2]), lowest, command.cost_terms


def test_the_worked_example_of_the_docs():
    example = _doc_example_module()
    assert cost_config_class("ee_floor") is example.EeFloorCostConfig
    start, free_lowest, free_terms = _lowest_ee(small_mpc())
    floor = start - 0.02
    costs = default_costs().updated("ee_floor", height=floor)
    assert list(costs)[-1] == "ee_floor"
    start_again, floored_lowest, terms = _lowest_ee(small_mpc(costs))
    assert start_again == start and "ee_floor" in terms and "ee_floor" not in free_terms
    assert free_lowest < floor - 0.03  # without the term the arm descends towards the goal
    assert floored_lowest > floor - 0.005  # with it, it stops at the floor
    with pytest.raises(ValueError, match="EeFloorCostConfig.weight"):
        example.EeFloorCostConfig(weight=-1.0)
