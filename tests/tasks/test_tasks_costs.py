"""Task terms of eqs. (8)-(10): modes decided from forecasts, costs that prefer the right plans."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from manicast.planner.costs.base import RolloutBatch
from manicast.planner.human import HumanForecast, WorstOccupancy, capsules_over_horizon
from manicast.robot.spheres import FRANKA_COARSE_SPHERES
from manicast.skeleton import FORECAST_JOINT_INDEX, WRIST_INDICES
from manicast.tasks.base import robot_base_rotation
from manicast.tasks.handover.cost import HandoverTask, object_in_hand
from manicast.tasks.handover.metrics import HandoverEvent
from manicast.tasks.handover.scene import HandoverScene
from manicast.tasks.stirring.cost import StirringTask, human_near_pot
from manicast.tasks.stirring.scene import StirringScene
from manicast.tasks.table_setting.cost import TableSettingTask
from manicast.tasks.table_setting.goals import goals_from_track
from manicast.tasks.table_setting.scene import TableSettingScene

RW = FORECAST_JOINT_INDEX["RWristOut"]


def forecast_with_wrist(points: np.ndarray) -> HumanForecast:
    """A forecast whose right wrist follows ``points (T, 3)``; other joints far from everything."""
    t = points.shape[0]
    joints = np.tile(np.array([-0.3, 0.0, 1.3]), (t, 7, 1))
    joints[:, RW] = points
    return HumanForecast(joints, np.array([-0.3, 0.0, 1.0]))


def batch_at(ee: np.ndarray, times: np.ndarray, rotation: np.ndarray | None = None) -> RolloutBatch:
    """A rollout batch whose plans put the end effector at ``ee (K, H, 3)``."""
    k, h, _ = ee.shape
    rot = np.broadcast_to(np.eye(3) if rotation is None else rotation, (k, h, 3, 3))
    z = torch.zeros(k, h, 7, dtype=torch.float64)
    return RolloutBatch(
        q=z,
        qd=z,
        qdd=z,
        durations=torch.full((h,), 0.02, dtype=torch.float64),
        times=torch.as_tensor(times, dtype=torch.float64),
        ee_position=torch.as_tensor(ee, dtype=torch.float64),
        ee_rotation=torch.as_tensor(np.array(rot), dtype=torch.float64),
    )


DOWN_ROT = np.diag([1.0, -1.0, -1.0])  # tool z axis pointing down


# ----------------------------------------------------------------------------- stirring
def test_pot_indicator_over_the_horizon():
    scene = StirringScene()
    px, py, _ = scene.pot_center
    far = np.tile([px - 0.5, py, 1.1], (25, 1))
    assert not human_near_pot(forecast_with_wrist(far), scene)
    inside = far.copy()
    inside[-1] = [px - 0.19, py, 1.3]  # only the last step, 0.19 m from the pot axis
    assert human_near_pot(forecast_with_wrist(inside), scene)
    edge = far.copy()
    edge[-1] = [px - 0.21, py, 1.3]
    assert not human_near_pot(forecast_with_wrist(edge), scene)
    # The paper's x >= 0.4 rule along the table's axis: the pot is at x = 0.6, epsilon = 0.2.
    assert px - scene.epsilon == pytest.approx(0.4)
    assert not human_near_pot(None, scene)


def test_worst_occupancy_reaching_the_pot():
    scene = StirringScene()
    px, py, _ = scene.pot_center
    shoulders = np.array([[px - 0.9, py + 0.2, 1.4], [px - 0.9, py - 0.2, 1.4]])
    assert human_near_pot(WorstOccupancy(shoulders, np.array([0.75, 0.75])), scene)
    assert not human_near_pot(WorstOccupancy(shoulders, np.array([0.6, 0.6])), scene)


def test_stirring_modes_and_cost_prefer_the_reference():
    task = StirringTask()
    s = task.scene
    start = s.circle_point(0.0)
    status = task.prepare(0.0, start, forecast_with_wrist(np.tile([-0.2, 0.0, 1.0], (25, 1))))
    assert status.mode == "stir"
    times = np.arange(1, 11) * 0.02
    on_circle = s.circle_point(s.omega * times)  # the circle from the current phase
    standing = np.tile(start, (10, 1))
    cost = task(batch_at(np.stack([on_circle, standing]), times, DOWN_ROT), None)
    assert cost.shape == (2, 10)
    assert cost[0].sum() < 1e-9 and cost[1, -1] > 0  # following the circle costs nothing
    near = forecast_with_wrist(np.tile([s.pot_center[0], s.pot_center[1], 1.1], (25, 1)))
    assert task.prepare(0.02, start, near).mode == "rest"
    at_rest = np.tile(s.rest_position, (10, 1))
    cost = task(batch_at(np.stack([at_rest, on_circle]), times, DOWN_ROT), None)
    assert cost[0].sum() < 1e-9 < cost[1].sum()
    assert task.mode_index("rest") == 1


def test_stirring_circle_starts_from_the_current_state():
    task = StirringTask()
    s = task.scene
    ee = s.circle_point(math.pi / 2)
    task.prepare(0.0, ee, None)
    ref = task.references(torch.tensor([0.0, 0.5], dtype=torch.float64)).numpy()
    assert ref[0] == pytest.approx(ee)
    assert ref[1] == pytest.approx(s.circle_point(math.pi / 2 + s.omega * 0.5))


def test_task_needs_prepare_and_scene_is_checked():
    with pytest.raises(ValueError, match="prepare"):
        StirringTask()(batch_at(np.zeros((1, 2, 3)), np.array([0.02, 0.04])), None)
    with pytest.raises(ValueError, match="epsilon"):
        StirringScene(epsilon=-1.0)
    with pytest.raises(ValueError, match="rest_position"):
        StirringScene(rest_position=(0.0, float("nan"), 1.0))


# ----------------------------------------------------------------------------- handover
def test_grasp_pose_standoff_towards_the_base():
    scene = HandoverScene(robot_base=(0.95, 0.0, 0.85), standoff=0.2)
    assert scene.grasp_position(np.array([0.5, 0.0, 1.1])) == pytest.approx([0.7, 0.0, 1.1])
    g = scene.grasp_position(np.array([0.95 - 0.3, 0.4, 1.0]))  # 0.5 m away along (-0.6, 0.8)
    assert np.linalg.norm(g[:2] - [0.65, 0.4]) == pytest.approx(0.2)
    assert np.linalg.norm(g[:2] - [0.95, 0.0]) == pytest.approx(0.3)


def test_handover_reaches_only_while_the_object_is_in_hand():
    ev = HandoverEvent(1.0, 3.0, (0.5, 0.0, 1.1), wrist=1)
    assert object_in_hand([ev], 2.0) is ev and object_in_hand([ev], 3.5) is None
    task = HandoverTask(HandoverScene(), [ev])
    wrist_path = np.tile([0.45, 0.1, 1.1], (25, 1))
    forecast = forecast_with_wrist(wrist_path)
    home = np.asarray(task.scene.home_position)
    assert task.prepare(0.5, home, forecast).mode == "wait"
    status = task.prepare(1.5, home, forecast)
    assert status.mode == "reach"
    assert status.target == pytest.approx(tuple(task.scene.grasp_position(wrist_path[-1])))
    # After the exchange the reach is completed, then the robot goes home.
    grasp = np.asarray(status.target)
    assert task.prepare(3.5, home, forecast).mode == "finish"
    assert task.prepare(3.52, home, forecast).target == pytest.approx(tuple(grasp))
    assert task.prepare(3.54, grasp, forecast).mode == "wait"
    task.prepare(2.0, home, forecast)
    assert task.prepare(3.0 + task.scene.finish_timeout_s + 0.1, home, forecast).mode == "wait"
    # WORST gives no wrist: keep waiting.
    fresh = HandoverTask(HandoverScene(), [ev])
    worst = WorstOccupancy(np.zeros((2, 3)), np.ones(2))
    assert fresh.prepare(1.5, home, worst).mode == "wait"
    assert WRIST_INDICES[ev.wrist] == RW


def test_handover_cost_prefers_the_grasp():
    ev = HandoverEvent(0.0, 3.0, (0.5, 0.0, 1.1), wrist=1)
    task = HandoverTask(HandoverScene(), [ev])
    home = np.asarray(task.scene.home_position)
    status = task.prepare(0.5, home, forecast_with_wrist(np.tile([0.5, 0.0, 1.1], (25, 1))))
    grasp = np.asarray(status.target)
    direction = (grasp - home) / np.linalg.norm(grasp - home)
    rot = np.eye(3)
    rot[:, 2] = direction  # tool axis along the approach; other columns irrelevant to the cost
    times = np.array([0.02, 0.04])
    ee = np.stack([np.tile(grasp, (2, 1)), np.tile(home, (2, 1))])
    cost = task(batch_at(ee, times, rot), None)
    assert cost[0].sum() == pytest.approx(0.0, abs=1e-9)
    assert cost[1, 0] == pytest.approx(100.0 * np.linalg.norm(grasp - home))


# ----------------------------------------------------------------------------- table setting
def test_goals_from_dwell_points():
    scene = TableSettingScene()
    t = np.arange(0, 6.0, 1 / 120)
    a, b = np.array([0.5, -0.3, 0.95]), np.array([0.5, 0.3, 0.95])
    tau = np.clip(t - 2.0, 0, 1)
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    wrist = a + s[:, None] * (b - a)
    goals = goals_from_track(t, wrist, scene)
    assert len(goals) == 2
    assert goals[0] == pytest.approx(tuple(scene.reachable(a + [0, 0, scene.hover])), abs=1e-4)
    assert goals[1] == pytest.approx(tuple(scene.reachable(b + [0, 0, scene.hover])), abs=1e-4)


def test_goal_sequence_advances_after_dwell():
    goals = [(0.6, -0.2, 1.0), (0.6, 0.2, 1.0)]
    task = TableSettingTask(TableSettingScene(dwell_s=0.1), goals)
    g0 = np.asarray(goals[0])
    assert task.prepare(0.0, g0 + 0.5, None).info["progress"] == 0
    task.prepare(1.0, g0, None)
    assert task.prepare(1.06, g0, None).info["progress"] == 0
    assert task.prepare(1.12, g0, None).info["progress"] == 1
    assert task.reached_s == [1.0]
    g1 = np.asarray(goals[1])
    task.prepare(2.0, g1, None)
    status = task.prepare(2.2, g1, None)
    assert status.mode == "done" and task.reached_s == [1.0, 2.0]
    with pytest.raises(ValueError, match="empty"):
        TableSettingTask(TableSettingScene(), [])


def test_table_setting_collision_term_pushes_away_from_the_human():
    task = TableSettingTask(TableSettingScene(), [(0.5, 0.0, 1.0)])
    task.prepare(0.0, np.array([0.5, 0.0, 1.0]), None)
    times = np.array([0.02])
    joints = np.tile(np.array([0.5, 0.0, 1.0]), (1, 7, 1))
    human = capsules_over_horizon(
        HumanForecast(joints, np.array([0.5, 0.0, 1.0])), times, torch.device("cpu"), torch.float64
    )
    ee = np.array([[[0.5, 0.0, 1.0]]])
    batch = batch_at(ee, times, DOWN_ROT)
    free = task(batch, None)
    batch.human = human
    # Every coarse sphere at the end effector, inside the human.
    s = FRANKA_COARSE_SPHERES.num_spheres
    batch.spheres = torch.as_tensor(np.repeat(ee[:, :, None, :], s, axis=2))
    batch.sphere_radii = torch.tensor(FRANKA_COARSE_SPHERES.radii, dtype=torch.float64)
    hit = task(batch, None)
    assert free.item() == pytest.approx(0.0, abs=1e-9)
    assert hit.item() > 100.0


def test_robot_base_faces_the_human():
    r = np.asarray(robot_base_rotation()).reshape(3, 3)
    assert r @ np.array([1.0, 0, 0]) == pytest.approx([-1.0, 0, 0])
