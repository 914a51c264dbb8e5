"""Closed-loop playback: a recorded partner, a forecaster at 120 Hz, the MPC at 50 Hz, a kinematic arm.

* :mod:`~manicast.sim.clock`: the two rates on one integer time base.
* :mod:`~manicast.sim.playback`: the partner replayed, histories and futures at 25 Hz.
* :mod:`~manicast.sim.forecasts`: the forecast stream of an episode (any forecaster, FUT, WORST).
* :mod:`~manicast.sim.arm`: the kinematic arm and the start configuration.
* :mod:`~manicast.sim.rollout`: :func:`run_episode`.
* :mod:`~manicast.sim.recording`: what a run records.
"""

from manicast.sim.arm import KinematicArm, solve_ik
from manicast.sim.clock import ClockConfig, SimClock
from manicast.sim.forecasts import ForecastTrack, forecast_track
from manicast.sim.playback import Playback
from manicast.sim.recording import Recording
from manicast.sim.rollout import ClosedLoopConfig, mpc_config, robot_config, run_episode

__all__ = [
    "ClockConfig",
    "ClosedLoopConfig",
    "ForecastTrack",
    "KinematicArm",
    "Playback",
    "Recording",
    "SimClock",
    "forecast_track",
    "mpc_config",
    "robot_config",
    "run_episode",
    "solve_ik",
]
