"""The closed loop: a replayed partner, a forecaster at 120 Hz, the MPC at 50 Hz, a kinematic arm.

One run (:func:`run_episode`) follows the paper's playback protocol:

1. The partner's recording is replayed at 120 Hz (:class:`~manicast.sim.playback.Playback`).
2. The forecaster is queried at every human frame on the latest 0.4 s, resampled to 25 Hz
   (:func:`~manicast.sim.forecasts.forecast_track`; the partner does not react to the robot, so
   all forecasts are computed up front in batches: the same numbers, faster).
3. At every MPC step (50 Hz, :class:`~manicast.sim.clock.SimClock`) the task decides its mode from
   the newest forecast and the measured end effector, the planner
   (:class:`~manicast.planner.mpc.ArmMPC`) plans with the task's cost, and the kinematic arm
   (:class:`~manicast.sim.arm.KinematicArm`) applies the command's acceleration for 20 ms under
   the FR3 limits.
4. Everything the metrics need is recorded (:class:`~manicast.sim.recording.Recording`).

The arm starts each run at rest at the task's start position (found by inverse kinematics). The
run is deterministic for a seed: the MPPI sampling is seeded and nothing else is random.
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
from tqdm.auto import tqdm

from manicast.data.episode import Episode
from manicast.forecast.conformal import (
    ACI_GAMMA,
    ONLINE_FEEDBACK,
    QUANTILE_STEP,
    Calibration,
    check_online,
    load_calibrations,
)
from manicast.planner.costs import default_costs
from manicast.planner.mpc import ArmMPC, ArmMPCConfig
from manicast.robot.config import FrankaConfig
from manicast.robot.distances import sphere_capsule_distance
from manicast.robot.human_model import HumanCapsules
from manicast.robot.kinematics import FrankaKinematics
from manicast.sim.arm import KinematicArm, solve_ik
from manicast.sim.clock import ClockConfig, SimClock
from manicast.sim.forecasts import ForecastTrack, RiskBound, forecast_track
from manicast.sim.loop import ControlLoop, HandedForecast
from manicast.sim.playback import Playback
from manicast.sim.recording import Recording, StepRecorder
from manicast.skeleton import WRIST_INDICES
from manicast.tasks.base import CollaborativeTask, robot_base_rotation

logger = logging.getLogger(__name__)


def closed_loop_mpc() -> ArmMPCConfig:
    """The planner of a closed-loop run: the paper's, with its own human-collision term off, on the CPU.

    The weight of ``costs["human_collision"]`` is 0: the task terms decide, as in the paper (table
    setting brings its own beta term). The robot's base is filled in per episode
    (:func:`mpc_config`).
    """
    costs = default_costs().updated("human_collision", weight=0.0)
    return ArmMPCConfig(costs=costs, device="cpu")


@dataclass(frozen=True)
class ClosedLoopConfig:
    """How a closed-loop run is simulated (paper defaults).

    Attributes:
        clock: human/forecast and MPC rates (120 Hz, 50 Hz). The planner's step
            ``mpc.time.dt`` is derived from ``clock.mpc_rate_hz`` (one rate, as in a live run).
        mpc: the planner, every field (:func:`closed_loop_mpc`: 500 particles, horizon 30 at
            20 ms, seed 0, the planner's own human-collision term off, device ``"cpu"``); its
            ``robot.base_position``/``base_rotation`` are replaced by the episode's robot base.
        start_s: episode time the run starts at, seconds.
        end_s: episode time it ends at (None: the end of the recording), seconds.
        threads: torch intra-op threads during the run (None: leave torch's setting).
        settle_s: time the planner runs before the first recorded step, with the partner frozen at
            the first frame (not recorded): the arm reaches the task's steady behaviour (e.g. moving
            along the stirring circle) before the playback starts, seconds.
        calibrations: directories written by ``manicast calibrate``; a forecaster whose name one of
            them carries plans around capsules inflated by its calibrated radii at ``alpha``.
        alpha: miss level of the risk-bounded planning (None: plain point forecasts).
        adaptive: adapt the radii online (``online_method``) instead of fixed radii.
        aci_gamma: ACI step size.
        online_method: ``"aci"`` (adaptive conformal inference, step ``aci_gamma``) or
            ``"quantile"`` (quantile tracking, step ``quantile_step``); see
            :mod:`manicast.forecast.conformal`.
        online_feedback: ``"horizon"`` (a forecast's whole truth 1 s later) or ``"per_step"`` (each
            horizon step's truth as soon as it exists); see :class:`~manicast.sim.forecasts.RiskBound`.
        quantile_step: the quantile tracker's step, a fraction of each element's largest
            calibration score.
        risk_variant: ``"marginal"`` (per step and joint) or ``"whole_horizon"`` radii.
        radius_segments: time segments of the inflated capsules (see :mod:`manicast.planner.human`).
    """

    #: Keys the override layer refuses (:mod:`manicast.config_overrides`): derived, never set.
    NOT_SETTABLE: ClassVar[dict[str, str]] = {
        "mpc.time.dt": "the MPC period is derived from clock.mpc_rate_hz (set the rate, e.g. "
        "clock.mpc_rate_hz=25)"
    }

    clock: ClockConfig = field(default_factory=ClockConfig)
    mpc: ArmMPCConfig = field(default_factory=closed_loop_mpc)
    start_s: float = 0.0
    end_s: float | None = None
    threads: int | None = None
    settle_s: float = 1.0
    calibrations: tuple[str, ...] = ()
    alpha: float | None = None
    adaptive: bool = False
    aci_gamma: float = ACI_GAMMA
    online_method: str = "aci"
    online_feedback: str = ONLINE_FEEDBACK
    quantile_step: float = QUANTILE_STEP
    risk_variant: str = "marginal"
    radius_segments: int = 5

    def _check_online(self) -> None:
        """Refuse a bad step size, radius variant, online method or feedback (naming the field)."""
        if not self.aci_gamma > 0:
            raise ValueError(f"ClosedLoopConfig.aci_gamma must be > 0 (got {self.aci_gamma!r})")
        if self.risk_variant not in ("marginal", "whole_horizon"):
            raise ValueError(
                f"ClosedLoopConfig.risk_variant must be marginal or whole_horizon (got {self.risk_variant!r})"
            )
        if not self.quantile_step > 0:
            raise ValueError(f"ClosedLoopConfig.quantile_step must be > 0 (got {self.quantile_step!r})")
        try:
            # Fixed radii never use the feedback: only an adaptive run needs it to fit the variant.
            variant = self.risk_variant if self.adaptive else "marginal"
            check_online(self.online_method, self.online_feedback, variant)
        except ValueError as err:
            raise ValueError(f"ClosedLoopConfig.online_method/online_feedback: {err}") from None

    def __post_init__(self) -> None:
        object.__setattr__(self, "calibrations", tuple(str(c) for c in self.calibrations))
        period = 1.0 / self.clock.mpc_rate_hz
        if self.mpc.time.dt != period:  # one rate: the planner's step is the MPC period
            mpc = replace(self.mpc, time=replace(self.mpc.time, dt=period))
            object.__setattr__(self, "mpc", mpc)
        if self.alpha is not None and not 0.0 < self.alpha < 1.0:
            raise ValueError(f"ClosedLoopConfig.alpha must lie in (0, 1) or be None (got {self.alpha!r})")
        if self.alpha is not None and not self.calibrations:
            raise ValueError("ClosedLoopConfig.alpha: risk-bounded planning needs calibrations (none given)")
        self._check_online()
        if self.radius_segments < 1:
            raise ValueError(f"ClosedLoopConfig.radius_segments must be >= 1 (got {self.radius_segments!r})")
        mppi = self.mpc.mppi
        if mppi.num_particles < 8:
            raise ValueError(
                f"ClosedLoopConfig.mpc.mppi.num_particles must be >= 8 (got {mppi.num_particles!r})"
            )
        if mppi.horizon < 2:
            raise ValueError(f"ClosedLoopConfig.mpc.mppi.horizon must be >= 2 (got {mppi.horizon!r})")
        if self.start_s < 0 or (self.end_s is not None and self.end_s <= self.start_s):
            raise ValueError(
                f"ClosedLoopConfig: need 0 <= start_s < end_s "
                f"(got start_s={self.start_s!r}, end_s={self.end_s!r})"
            )
        if self.settle_s < 0:
            raise ValueError(f"ClosedLoopConfig.settle_s must be >= 0 (got {self.settle_s!r})")
        if self.threads is not None and self.threads < 1:
            raise ValueError(f"ClosedLoopConfig.threads must be >= 1 or None (got {self.threads!r})")


def robot_config(
    base_position: tuple[float, float, float], robot: FrankaConfig | None = None
) -> FrankaConfig:
    """The FR3 standing at ``base_position`` (world metres), facing the human side (-x).

    Args:
        base_position: the base (``link0``) origin, world frame, metres.
        robot: the arm's other settings (poses, limits); None: the defaults.
    """
    robot = robot if robot is not None else FrankaConfig()
    x, y, z = base_position
    return replace(robot, base_position=(x, y, z), base_rotation=robot_base_rotation())


def mpc_config(config: ClosedLoopConfig, robot: FrankaConfig) -> ArmMPCConfig:
    """The planner's config for a closed-loop run: ``config.mpc`` with the episode's ``robot``."""
    return replace(config.mpc, robot=robot)


def human_robot_distance(
    kinematics: FrankaKinematics, q: np.ndarray, joints: np.ndarray, waist: np.ndarray
) -> np.ndarray:
    """Smallest distance (metres) between the arm's moving fine spheres and the partner's capsules.

    The capsules are the robot's occupancy model of a person (torso, upper arms, forearms, hands;
    :class:`~manicast.robot.human_model.HumanCapsules`) around the partner's actual joints.

    Args:
        kinematics: the arm's kinematics with its fine sphere model.
        q: ``(N, 7)`` joint positions, radians.
        joints: ``(N, 7, 3)`` the partner's actual joints at the same times, metres.
        waist: ``(N, 3)`` the partner's waist reference, metres.

    Returns:
        ``(N,)`` signed distances in metres (negative: overlap).
    """
    if len(q) == 0:  # no step (a live run that ended before its first one)
        return np.zeros(0, dtype=np.float64)
    fk = kinematics.forward(torch.from_numpy(np.asarray(q, dtype=np.float64)))
    moving = list(kinematics.sphere_model.moving)
    centres = fk.spheres[:, moving]  # (N, S, 3)
    radii = kinematics.sphere_radii[moving]
    caps = HumanCapsules.from_joints(torch.from_numpy(joints), torch.from_numpy(waist))  # H = N
    d = sphere_capsule_distance(centres, radii, caps.a, caps.b, caps.radii)  # (N, S, C)
    return d.amin(dim=(1, 2)).numpy()


def _start_configuration(
    arm: KinematicArm, robot: FrankaConfig, position: np.ndarray, tool_axis: np.ndarray | None
) -> tuple[np.ndarray, float]:
    """Inverse kinematics of the start from the stirring and the rest pose; position only if needed."""
    best = (np.asarray(robot.stir_pose, dtype=np.float64), float("inf"))
    for axis in (tool_axis, None) if tool_axis is not None else (None,):
        for seed in (robot.stir_pose, robot.rest_pose):
            q, err = solve_ik(arm.kinematics, position, axis, np.asarray(seed, dtype=np.float64))
            if err < best[1]:
                best = (q, err)
        if best[1] <= 0.01:
            break
    return best


#: Loaded calibrations by their paths and files' (mtime, size): runs of one process share them.
_CALIBRATION_CACHE: dict[tuple[Any, ...], dict[str, Calibration]] = {}
#: Distinct calibration sets kept in :data:`_CALIBRATION_CACHE` (the oldest is dropped).
CALIBRATION_CACHE_SIZE = 4


def _calibration_files(path: str) -> tuple[Any, ...]:
    """What identifies a ``--calibration`` path's contents: each calibration file's path, mtime and size."""
    from manicast.forecast.conformal import CALIBRATION_JSON, RADII_NPZ

    root = Path(path).resolve()
    folders = [root.parent] if root.name == CALIBRATION_JSON else [root, *sorted(root.glob("*/"))]
    out = []
    for folder in folders:
        for name in (CALIBRATION_JSON, RADII_NPZ):
            f = folder / name
            if f.is_file():
                st = f.stat()
                out.append((str(f), st.st_mtime_ns, st.st_size))
    return (str(root), *out)


def cached_calibrations(paths: tuple[str, ...]) -> dict[str, Calibration]:
    """:func:`~manicast.forecast.conformal.load_calibrations` of ``paths``, loaded once per process.

    The cache key is every calibration file's path, modification time (ns) and size, so a
    calibration written again (``manicast calibrate`` into a fresh directory, or a file replaced) is
    read again. The calibrations are shared between runs: nothing in the closed loop modifies them.
    """
    key = tuple(_calibration_files(p) for p in paths)
    if key not in _CALIBRATION_CACHE:
        while len(_CALIBRATION_CACHE) >= CALIBRATION_CACHE_SIZE:
            _CALIBRATION_CACHE.pop(next(iter(_CALIBRATION_CACHE)))
        _CALIBRATION_CACHE[key] = load_calibrations(paths)
    return _CALIBRATION_CACHE[key]


def risk_bound(config: ClosedLoopConfig, playback: Playback, track: ForecastTrack) -> RiskBound | None:
    """The run's :class:`~manicast.sim.forecasts.RiskBound`, or None (no alpha, WORST, FUT, no calibration).

    The calibrations are loaded once per process (:func:`cached_calibrations`).

    Raises:
        ValueError: for an alpha that a split-conformal calibration lacks.
    """
    if config.alpha is None or track.occupancy is not None or track.name == "fut":
        return None
    calibration = cached_calibrations(config.calibrations).get(track.name)
    if calibration is None:
        logger.info("risk-bounded planning: no calibration of %r: plain forecasts", track.name)
        return None
    quantile = config.online_method == "quantile"
    return RiskBound(
        calibration,
        config.alpha,
        playback,
        track,
        config.adaptive,
        config.quantile_step if quantile else config.aci_gamma,
        config.risk_variant,
        method=config.online_method,
        feedback=config.online_feedback,
    )


def _frame_signals(playback: Playback, track: ForecastTrack) -> dict[str, np.ndarray]:
    """Per-frame arrays the offline (released) evaluation reads."""
    parts = [playback.joints[..., 0], playback.waist[:, None, 0]]
    if playback.waist_right is not None:
        parts.append(playback.waist_right[:, None, 0])
    return {
        "frame_times": playback.frame_times(),
        "frame_forecast_wrists": track.joints[:, -1][:, list(WRIST_INDICES)].astype(np.float64),
        "frame_current_x_max": np.concatenate(parts, axis=1).max(axis=1).astype(np.float64),
        "frame_wrists": playback.joints[:, list(WRIST_INDICES)].astype(np.float64),
    }


def _step_range(config: ClosedLoopConfig, clock: SimClock, playback: Playback) -> range:
    """MPC steps of the run between ``config.start_s`` and ``config.end_s``.

    Raises:
        ValueError: when no step lies in between.
    """
    first = int(np.ceil(config.start_s * config.clock.mpc_rate_hz - 1e-9))
    steps_total = clock.num_mpc_steps(playback.num_frames)
    last = (
        steps_total
        if config.end_s is None
        else min(steps_total, int(np.floor(config.end_s * config.clock.mpc_rate_hz + 1e-9)) + 1)
    )
    if last <= first:
        episode = playback.episode
        raise ValueError(
            f"{episode.source or episode.name}: no MPC step between start_s={config.start_s} and "
            f"end_s={config.end_s} (episode of {playback.duration_s:.2f} s)"
        )
    return range(first, last)


def start_arm(task: CollaborativeTask, robot: FrankaConfig, dt: float) -> tuple[KinematicArm, float]:
    """The kinematic arm at rest at the task's start position, and the IK's position error in metres."""
    arm = KinematicArm(robot, dt)
    q0, ik_error = _start_configuration(arm, robot, np.asarray(task.start_position()), task.start_tool_axis())
    if ik_error > 0.01:
        logger.warning("start position %s reached only to %.3f m", task.start_position(), ik_error)
    arm.reset(q0)
    return arm, ik_error


def _drive(
    loop: ControlLoop,
    arm: KinematicArm,
    playback: Playback,
    track: ForecastTrack,
    steps: range,
    config: ClosedLoopConfig,
    risk: RiskBound | None,
    progress: bool,
) -> tuple[StepRecorder, float]:
    """Settle, then playback -> loop.step -> kinematic arm -> recording; the rows and the loop's seconds."""
    clock = SimClock(config.clock)

    def handed(frame: int) -> HandedForecast:
        radii = None if risk is None else risk.radii(frame)
        planner_input = track.planner_input(frame, radii, config.radius_segments)
        return HandedForecast(frame, clock.frame_time(frame), planner_input, extra=track.joints[frame])

    first = steps[0]
    settle = handed(clock.latest_frame(first))
    for _ in range(int(round(config.settle_s * config.clock.mpc_rate_hz))):
        step = loop.step(clock.mpc_time(first), arm.state(), settle)
        arm.command(step.command.position, step.command.acceleration)
    recorder = StepRecorder()
    t_loop = time.perf_counter()
    desc = f"{loop.task.name}/{track.name}"
    for index in tqdm(steps, desc=desc, unit="step", disable=not progress, leave=False):
        frame = clock.latest_frame(index)
        loop.offer(handed(frame))
        step = loop.step(clock.mpc_time(index), arm.state())
        mode = loop.task.mode_index(step.status.mode)
        recorder.add(step, mode, frame, playback.joints[frame], playback.waist[frame], track.joints[frame])
        arm.command(step.command.position, step.command.acceleration)
    return recorder, time.perf_counter() - t_loop


def _run_meta(
    episode: Episode,
    partner: str,
    task: CollaborativeTask,
    track: ForecastTrack,
    config: ClosedLoopConfig,
    base: tuple[float, float, float],
    playback: Playback,
    risk: RiskBound | None,
) -> dict[str, Any]:
    """A run's metadata (timings are added by the caller)."""
    return {
        "task": task.name,
        "modes": list(task.modes),
        "forecaster": track.name,
        "episode": episode.name,
        "source": episode.source,
        "partner": partner,
        "seed": config.mpc.mppi.seed,
        "config": asdict(config),
        "robot_base": list(base),
        "start_ik_error_m": None,
        "forecast_s": None,
        "loop_s": None,
        "real_time_factor": None,
        "filled_fraction": playback.filled_fraction,
        "task_description": task.describe(),
        "risk": None if risk is None else risk.summary(),
    }


def run_episode(
    episode: Episode,
    partner: str,
    task: CollaborativeTask,
    forecaster: Any,
    config: ClosedLoopConfig | None = None,
    robot_base: tuple[float, float, float] | None = None,
    progress: bool = False,
    track: ForecastTrack | None = None,
) -> Recording:
    """Run one closed-loop episode (see the module docstring).

    Args:
        episode: the recording (120 Hz), with the partner's forecast joints and waist.
        partner: the person replayed as the robot's partner.
        task: the task (its scene gives the robot base unless ``robot_base`` is given).
        forecaster: a :class:`~manicast.forecast.protocol.Forecaster`, the FUT oracle
            (:class:`~manicast.sim.forecasts.PlaybackFuture`) or WORST.
        config: simulation settings.
        robot_base: override of the Franka base position, world metres.
        progress: show a progress bar over the MPC steps.
        track: precomputed forecasts of this partner (skips forecasting).

    Returns:
        The :class:`Recording`.
    """
    config = config or ClosedLoopConfig()
    playback = Playback(episode, partner)
    if playback.rate_hz != config.clock.human_rate_hz:
        raise ValueError(
            f"{episode.source or episode.name}: rate_hz: the clock replays at "
            f"{config.clock.human_rate_hz} Hz (got an episode at {playback.rate_hz} Hz)"
        )
    old_threads = torch.get_num_threads()
    if config.threads is not None:
        torch.set_num_threads(config.threads)
    try:
        t0 = time.perf_counter()
        if track is None:
            track = forecast_track(playback, forecaster)
        forecast_s = time.perf_counter() - t0
        base = robot_base if robot_base is not None else task.scene.robot_base
        robot = robot_config(base, config.mpc.robot)
        arm, ik_error = start_arm(task, robot, SimClock(config.clock).mpc_dt)
        loop = ControlLoop(task, ArmMPC(mpc_config(config, robot), task_costs=[task]), robot)
        loop.reset()
        steps = _step_range(config, SimClock(config.clock), playback)
        risk = risk_bound(config, playback, track)
        recorder, loop_s = _drive(loop, arm, playback, track, steps, config, risk, progress)
    finally:
        torch.set_num_threads(old_threads)
    distance = human_robot_distance(
        arm.kinematics,
        np.asarray(recorder.rows["q"]),
        np.asarray(recorder.rows["human"]),
        np.asarray(recorder.rows["waist"]),
    )
    meta = _run_meta(episode, partner, task, track, config, base, playback, risk)
    sim_s = len(steps) / config.clock.mpc_rate_hz
    meta.update(
        start_ik_error_m=ik_error,
        forecast_s=forecast_s,
        loop_s=loop_s,
        real_time_factor=sim_s / loop_s if loop_s > 0 else None,
    )
    logger.info(
        "%s %s with %s: %d steps (%.1f s simulated) in %.1f s",
        task.name,
        episode.name,
        track.name,
        len(steps),
        sim_s,
        loop_s,
    )
    return Recording(**recorder.arrays(distance), **_frame_signals(playback, track), meta=meta)
