"""The forecast stream of a closed-loop episode: one forecast per 120 Hz human frame.

In the playback protocol the partner is a recording: it does not react to the robot, so the
forecast made at frame ``k`` depends only on the recording up to ``k``. Computing all of them up
front, in batches, gives exactly the forecasts an online loop querying the forecaster at every
frame would get (forecasters are stateless), at a fraction of the cost; the loop then hands the
newest one to the MPC at each 50 Hz step.

Three kinds of forecaster plug in:

* any :class:`~manicast.forecast.protocol.Forecaster` (CUR, CVM, trained STS-GCN checkpoints),
  wrapped in :class:`~manicast.forecast.protocol.WorldForecaster` for the frame change;
* the FUT oracle, :class:`PlaybackFuture`: the recorded future of the partner;
* an *occupancy* forecaster such as WORST (``pose_forecast = False`` and an ``occupancy(history)``
  method returning shoulder spheres), handed to the planner as
  :class:`~manicast.planner.human.WorstOccupancy`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from manicast.forecast.protocol import Forecaster, WorldForecaster
from manicast.planner.human import HumanForecast, WorstOccupancy
from manicast.sim.playback import Playback

logger = logging.getLogger(__name__)


class PlaybackFuture:
    """FUT: the partner's recorded future, read from the playback (an oracle, not a model)."""

    name = "fut"
    heading = "none"
    oracle = True

    def forecast(self, history: np.ndarray) -> np.ndarray:
        """FUT cannot forecast from a history alone; the closed loop reads the playback instead."""
        raise ValueError("FUT is an oracle: it needs the recording (use it through manicast.sim)")


def is_occupancy(forecaster: Any) -> bool:
    """True for occupancy forecasters (WORST): no pose forecast, an ``occupancy`` method."""
    return getattr(forecaster, "pose_forecast", True) is False and hasattr(forecaster, "occupancy")


def resolve_forecaster(spec: str | Path | Any) -> Any:
    """A forecaster from a name (``cur``, ``cvm``, ``fut``, ``worst``), a checkpoint path or an object.

    Checkpoints load on the fast inference path.

    Raises:
        ValueError: for an unknown name; FileNotFoundError for a missing checkpoint.
    """
    if not isinstance(spec, (str, Path)):
        return spec
    text = str(spec)
    if text.strip().lower() == "fut":
        return PlaybackFuture()
    path = Path(text)
    if path.suffix or path.exists():
        from manicast.forecast.registry import load_forecaster

        return load_forecaster(path, fast=True)
    from manicast.forecast.registry import make_forecaster

    return make_forecaster(text)


@dataclass
class ForecastTrack:
    """All forecasts of one episode, world frame.

    Attributes:
        name: the forecaster's name.
        frames: ``(N,)`` human frame of each forecast (every frame of the recording).
        joints: ``(N, T_fut, J, 3)`` float32 forecast poses in metres (for an occupancy forecaster,
            its nominal pose: the current pose held).
        waist: ``(N, 3)`` float32 waist reference at each frame, metres.
        rate_hz: rate of the forecast steps (25 Hz).
        occupancy: for WORST, ``(centres (N, S, 3), radii (N,))`` in metres; None otherwise.
    """

    name: str
    frames: np.ndarray
    joints: np.ndarray
    waist: np.ndarray
    rate_hz: float
    occupancy: tuple[np.ndarray, np.ndarray] | None = None

    def planner_input(self, frame: int) -> HumanForecast | WorstOccupancy:
        """What the planner gets for the forecast made at ``frame``."""
        if self.occupancy is not None:
            centres, radii = self.occupancy
            return WorstOccupancy(centres[frame], np.full(centres.shape[1], radii[frame]))
        return HumanForecast(self.joints[frame], self.waist[frame], self.rate_hz)


def forecast_track(playback: Playback, forecaster: Forecaster | Any, batch_size: int = 2048) -> ForecastTrack:
    """Forecast at every frame of a playback (see the module docstring).

    Args:
        playback: the replayed partner.
        forecaster: a pose forecaster, :class:`PlaybackFuture` or an occupancy forecaster.
        batch_size: frames per forecaster call.

    Returns:
        The :class:`ForecastTrack`.

    Raises:
        ValueError: if the forecaster returns a wrong shape or a non-finite value.
    """
    n = playback.num_frames
    frames = np.arange(n)
    name = str(getattr(forecaster, "name", type(forecaster).__name__))
    waist = playback.waists(frames)
    joints = np.empty((n, playback.horizon, playback.joints.shape[1], 3), np.float32)
    occupancy = None
    if getattr(forecaster, "oracle", False):
        for s in range(0, n, batch_size):
            joints[s : s + batch_size] = playback.futures(frames[s : s + batch_size])
    elif is_occupancy(forecaster):
        centres_all, radii_all = [], []
        for s in range(0, n, batch_size):
            hist = playback.histories(frames[s : s + batch_size])
            centres, radius = forecaster.occupancy(hist)
            centres_all.append(np.asarray(centres, np.float32))
            radii_all.append(np.asarray(radius, np.float32).reshape(-1))
            joints[s : s + batch_size] = np.repeat(hist[:, -1:], playback.horizon, axis=1)
        occupancy = (np.concatenate(centres_all), np.concatenate(radii_all))
    else:
        world = WorldForecaster(forecaster)
        for s in range(0, n, batch_size):
            chunk = frames[s : s + batch_size]
            out = np.asarray(world.forecast(playback.histories(chunk), waist[chunk]), np.float32)
            if out.shape != (chunk.size, *joints.shape[1:]):
                raise ValueError(
                    f"forecaster {name!r} returned shape {out.shape}, "
                    f"expected {(chunk.size, *joints.shape[1:])}"
                )
            joints[s : s + chunk.size] = out
    if not np.isfinite(joints).all():
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(joints))[0])
        raise ValueError(f"forecaster {name!r} produced a non-finite forecast at index {bad}")
    logger.debug("forecast %d frames of %s with %s", n, playback.episode.name, name)
    return ForecastTrack(name, frames, joints, waist, playback.model_rate_hz, occupancy)
