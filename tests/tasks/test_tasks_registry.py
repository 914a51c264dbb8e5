"""The task registry: CoMaD's three tasks by name, and a fourth toy task registered, built and run.

The toy task below is the worked example of ``docs/adding_a_task.md`` (every Python block of that
page appears verbatim in this file, which :func:`test_the_docs_example_is_this_file` checks).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
import torch

from manicast import world
from manicast.config_overrides import apply_values
from manicast.conventions import TASK_NAMES
from manicast.data.episode import Episode
from manicast.data.synth.generate import generate_episode, participants
from manicast.forecast.transition_costs import CMAX_FACTORIES, TransitionCostConfig, task_cmax
from manicast.planner.costs.base import RolloutBatch
from manicast.planner.human import HumanForecast, WorstOccupancy
from manicast.report.tables import planning_markdown, task_title
from manicast.sim.evaluate import PlanEvalConfig, planning_table, run_planning, segments_for
from manicast.sim.rollout import ClosedLoopConfig
from manicast.skeleton import FORECAST_JOINTS, WRIST_INDICES
from manicast.tasks.base import CollaborativeTask, Forecast, TaskStatus, check_point, check_positive
from manicast.tasks.handover.scene import HandoverScene
from manicast.tasks.metrics.common import summarize
from manicast.tasks.metrics.table import MetricRow, PlanningTable, Recordings, TableSettings
from manicast.tasks.registry import TASK_SPECS, make_task, register_task, task_spec, unregister_task
from manicast.tasks.segments import Segment, SegmentSettings
from manicast.tasks.spec import TaskInputs, TaskSpec
from manicast.tasks.stirring.scene import StirringScene

DOCS = Path(__file__).resolve().parents[2] / "docs" / "adding_a_task.md"
FAST = apply_values(
    ClosedLoopConfig(settle_s=0.2, threads=1), {"mpc.mppi.num_particles": 16, "mpc.mppi.horizon": 10}
)


# --- the toy task: what tasks/point_hold/scene.py would hold ---------------------------------------
@dataclass(frozen=True)
class PointHoldScene:
    """Hold the end effector at ``point``; back off to ``retreat`` while a wrist is forecast near it.

    Attributes:
        point: where the end effector is held, world frame, metres.
        retreat: where it waits while the partner is near the point, metres.
        clearance: forecast wrist-to-point distance below which the robot yields, metres.
        position_weight: cost per metre of distance to the current target.
        robot_base: the Franka base (the robot replaces the person nearest it in a recording).
    """

    point: tuple[float, float, float] = (0.70, 0.0, world.TABLE_TOP_Z + 0.30)
    retreat: tuple[float, float, float] = (0.82, 0.0, world.TABLE_TOP_Z + 0.40)
    clearance: float = 0.15
    position_weight: float = 100.0
    robot_base: tuple[float, float, float] = world.ROBOT_BASE

    def __post_init__(self) -> None:
        for f in ("point", "retreat", "robot_base"):
            object.__setattr__(self, f, check_point(getattr(self, f), "PointHoldScene", f))
        check_positive(self.clearance, "PointHoldScene", "clearance")
        check_positive(self.position_weight, "PointHoldScene", "position_weight", allow_zero=True)


# --- tasks/point_hold/cost.py: the task cost and its modes -----------------------------------------
class PointHoldTask(CollaborativeTask):
    """Cost ``position_weight * ||ee_t - target||``; target the point (``hold``) or retreat (``yield``)."""

    name: ClassVar[str] = "point_hold"
    modes: ClassVar[tuple[str, ...]] = ("hold", "yield")
    requires: ClassVar[frozenset[str]] = frozenset()  # cost reads the pose only

    def __init__(self, scene: PointHoldScene) -> None:
        super().__init__()
        self.scene = scene

    def prepare(self, time_s: float, ee_position: np.ndarray, forecast: Forecast | None) -> TaskStatus:
        """Yield while any forecast wrist (any step) is within ``clearance`` of the point."""
        near = False
        if forecast is not None and not isinstance(forecast, WorstOccupancy):
            wrists = np.asarray(forecast.joints)[:, list(WRIST_INDICES)]  # (T_fut, 2, 3)
            gap = np.linalg.norm(wrists - np.asarray(self.scene.point), axis=-1)
            near = bool((gap < self.scene.clearance).any())
        target = self.scene.retreat if near else self.scene.point
        self.status = TaskStatus("yield" if near else "hold", target, {})
        return self.status

    def start_position(self) -> tuple[float, float, float]:
        """The robot starts at the point."""
        return self.scene.point

    def cost(self, batch: RolloutBatch) -> torch.Tensor:
        """Per-step cost ``(K, H)``: distance to the current target, per metre."""
        target = self.tensor(self.status.target, batch)
        return self.scene.position_weight * (batch.ee_position - target).norm(dim=-1)


# --- tasks/point_hold/segments.py and table.py ------------------------------------------------------
def point_hold_segments(episode: Episode, scene: PointHoldScene, settings: SegmentSettings) -> list[Segment]:
    """The whole episode (the toy task has no discrete interaction)."""
    return [(0.0, None)]


def point_hold_table(recordings: Recordings, scene: PointHoldScene, settings: TableSettings) -> PlanningTable:
    """One row: the end effector's final distance to the point, mm."""
    point = np.asarray(scene.point)
    cells: dict[str, Any] = {
        model: summarize([1000.0 * float(np.linalg.norm(r.ee[-1] - point)) for r in recs], "mm")
        for model, recs in recordings.items()
    }
    row = MetricRow("final_distance_mm", "Final distance to the point (mm)", cells, "lower")
    return PlanningTable("point_hold", list(recordings), [row])


# --- tasks/point_hold/__init__.py: the spec ---------------------------------------------------------
def build(scene: PointHoldScene, inputs: TaskInputs) -> PointHoldTask:
    """The toy task needs no ground truth."""
    return PointHoldTask(scene)


SPEC = TaskSpec(
    name="point_hold",
    title="Point hold",
    scene_type=PointHoldScene,
    build=build,
    segments=point_hold_segments,
    table=point_hold_table,
)


# --- the tests ---------------------------------------------------------------------------------------
@pytest.fixture
def point_hold():
    register_task(SPEC)
    try:
        yield SPEC
    finally:
        unregister_task(SPEC.name)


@pytest.fixture(scope="module")
def episode() -> Episode:
    return generate_episode("handover", 3, participants(0), 0, quick=True).episode


def _forecast(wrist: tuple[float, float, float]) -> HumanForecast:
    joints = np.tile(np.array([0.0, 0.0, 1.2]), (25, len(FORECAST_JOINTS), 1))
    joints[:, WRIST_INDICES[1]] = wrist
    return HumanForecast(joints, np.array([0.0, 0.0, 1.0]))


def test_comad_tasks_are_registered_in_the_printed_order():
    assert tuple(TASK_SPECS) == TASK_NAMES
    for alias, name in (("stirring", "reactive_stirring"), ("Table-Setting", "table_setting")):
        assert task_spec(alias) is TASK_SPECS[name]
    with pytest.raises(ValueError, match="unknown task 'juggling'"):
        task_spec("juggling")
    with pytest.raises(ValueError, match="already registered"):
        register_task(TASK_SPECS["handover"])
    with pytest.raises(ValueError, match="not a task added by register_task"):
        unregister_task("handover")


def test_each_spec_points_at_the_forecast_cmax_of_its_name_and_titles_its_table():
    for name, spec in TASK_SPECS.items():
        assert CMAX_FACTORIES[name] is spec.cmax
        table = spec.table({}, spec.scene(), PlanEvalConfig())
        assert table.task == name and table.rows
        assert planning_markdown(table).startswith(f"### {spec.title}\n")
    with pytest.raises(ValueError, match="found 'point_hold'"):
        task_cmax("point_hold", TransitionCostConfig())


def test_a_spec_rejects_a_scene_of_another_task():
    with pytest.raises(TypeError, match="reactive_stirring: scene: expected StirringScene .got HandoverS"):
        task_spec("stirring").make(TaskInputs("partner"), HandoverScene())
    with pytest.raises(ValueError, match="TaskSpec.name: expected lower_snake_case"):
        TaskSpec("Point Hold", "x", PointHoldScene, build, point_hold_segments, point_hold_table)


def test_eval_config_holds_a_scene_per_task_by_any_spelling():
    config = PlanEvalConfig(scenes={"stirring": StirringScene(epsilon=0.3)})
    assert list(config.scenes) == list(TASK_NAMES)
    assert config.scene("reactive_stirring").epsilon == 0.3
    assert config.scene("handover") == HandoverScene()
    with pytest.raises(TypeError, match="expected HandoverScene"):
        PlanEvalConfig(scenes={"handover": StirringScene()})


def test_a_task_built_from_inputs_equals_the_one_built_from_its_recording(episode):
    recorded, inputs = make_task("handover", episode)
    assert inputs.replaced is not None and recorded.events
    live, same = task_spec("handover").make(TaskInputs(inputs.partner, events=inputs.events))
    assert same.replaced is None
    assert live.describe() == recorded.describe()
    forecast = _forecast(recorded.events[0].location)
    for t in (recorded.events[0].start_s, recorded.events[0].exchange_s):
        ee = np.asarray(recorded.start_position())
        assert live.prepare(t, ee, forecast) == recorded.prepare(t, ee, forecast)


def test_the_toy_task_is_found_built_without_a_recording_and_unregistered(point_hold):
    assert task_spec("point_hold") is point_hold and list(TASK_SPECS)[-1] == "point_hold"
    assert task_title("point_hold") == "Point hold"
    assert isinstance(PlanEvalConfig().scene("point_hold"), PointHoldScene)
    task, inputs = point_hold.make(TaskInputs("partner"))
    scene = task.scene
    assert task.prepare(0.0, np.asarray(scene.point), _forecast((0.0, 0.0, 1.0))).mode == "hold"
    near = (scene.point[0] - 0.05, scene.point[1], scene.point[2])
    assert task.prepare(0.02, np.asarray(scene.point), _forecast(near)).target == scene.retreat


def test_the_toy_task_runs_in_closed_loop_and_makes_its_table(point_hold, episode):
    events = PlanEvalConfig(segments="events")
    assert segments_for("point_hold", episode, events) == [(0.0, None)]
    config = PlanEvalConfig(closed_loop=ClosedLoopConfig(**{**FAST.__dict__, "end_s": 0.4}))
    recs = run_planning([episode], "point_hold", {"cur": "cur", "fut": "fut"}, config)
    assert [r.num_steps for r in recs["cur"]] == [21]  # 0 .. 0.4 s at 50 Hz
    assert recs["cur"][0].meta["replaced"] != recs["cur"][0].meta["partner"]
    table = planning_table("point_hold", recs, config)
    cell = table.row("final_distance_mm").cells["cur"]
    assert cell.n == 1 and 0.0 <= cell.mean < 100.0  # it starts at the point and holds it
    assert planning_markdown(table).startswith("### Point hold\n")


def test_after_unregistering_the_toy_task_is_gone():
    assert "point_hold" not in TASK_SPECS and "point_hold" not in CMAX_FACTORIES
    with pytest.raises(ValueError, match="unknown task"):
        task_spec("point_hold")


def test_the_docs_example_is_this_file():
    text = DOCS.read_text(encoding="utf-8")
    blocks = [b.split("```", 1)[0] for b in text.split("```python\n")[1:]]
    assert blocks, f"{DOCS}: no python blocks"
    source = Path(__file__).read_text(encoding="utf-8")
    for block in blocks:
        assert block in source, f"{DOCS}: this block is not in {Path(__file__).name}:\n{block}"
