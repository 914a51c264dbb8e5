"""Risk bounds of a live run: calibrated radii for each live forecast, split or adapted from the stream.

:class:`LiveRiskBound` is the offline :class:`~manicast.sim.forecasts.RiskBound` fed by a stream
instead of a playback: the same level, feedback rule and online method
(:meth:`~manicast.forecast.conformal.Calibration.online`: ACI or quantile tracking), the same
bookkeeping (it is a subclass; only where histories, truths and forecasts come from differs).
Frames are numbered on the stream's grid, ``round(time_s * stream_rate_hz)`` as the
:class:`~manicast.runtime.history.HistoryBuffer` places them; the forecast made at grid frame ``k``
gets its radii when it is issued, from what the stream delivered up to ``k`` only:

* split conformal: the calibrated radii (normalised scores: ``q * sigma(history_k)``, the
  forecast's own streamed ``(T_hist, 7, 3)`` history, which equals the offline playback's);
* adaptive (``ClosedLoopConfig.adaptive``): each issued forecast is kept with its stream time and
  radii; with per-step feedback step ``h``'s truth (the pose at ``t_k + (h + 1) / 25`` s,
  interpolated between the two streamed frames around it as the playback interpolates) is scored
  and updates the online method once the issuing frame is ``ceil((h + 1) * 120 / 25)`` grid
  frames after ``k``; with horizon feedback the whole truth once it is 1 s (120 frames) after.
  A truth that needs a frame the stream lacked (a hole, a missing joint) is skipped.

Updates happen when a forecast is issued (:meth:`LiveRiskBound.issue`), so a truth the stream
delivers after that frame changes nothing issued at or before it (tested).
"""

from __future__ import annotations

import logging
import threading
from collections import deque
from typing import Any

import numpy as np

from manicast.conventions import MOCAP_RATE_HZ
from manicast.data.windows import WindowConfig
from manicast.runtime.history import StreamHistory, interpolate_frames
from manicast.runtime.interfaces import OBSERVATION_JOINTS, HumanObservation
from manicast.sim.forecasts import RiskBound, is_occupancy
from manicast.sim.rollout import ClosedLoopConfig, cached_calibrations

logger = logging.getLogger(__name__)

#: Stream frames kept for the truths, seconds (the horizon is 1 s; a little more for late issues).
KEPT_S = 1.5


class LiveRiskBound(RiskBound):
    """Calibrated radii ``(T_fut, P)`` metres for each live forecast (see the module docstring).

    Args:
        calibration: the :class:`~manicast.forecast.conformal.Calibration` of the run's forecaster.
        alpha: miss level (calibrated, for split conformal; any in (0, 1) for adaptive).
        adaptive, gamma, variant, hand_length, method, feedback: as in
            :class:`~manicast.sim.forecasts.RiskBound`.
        stream_rate_hz: the stream's frame grid, Hz.
        window: the window protocol (model rate, horizon, joints) of the forecaster's histories.

    Raises:
        ValueError: as :class:`~manicast.sim.forecasts.RiskBound`.
    """

    def __init__(
        self,
        calibration: Any,
        alpha: float,
        adaptive: bool = False,
        gamma: float = 0.005,
        variant: str = "marginal",
        hand_length: float | None = None,
        method: str = "aci",
        feedback: str = "horizon",
        stream_rate_hz: float = MOCAP_RATE_HZ,
        window: WindowConfig | None = None,
    ) -> None:
        window = window or WindowConfig()
        self.stream_rate_hz, self.model_rate_hz = float(stream_rate_hz), float(window.model_rate_hz)
        self.horizon = int(window.horizon)
        ratio = self.stream_rate_hz / self.model_rate_hz
        self._setup(calibration, alpha, ratio, self.horizon, adaptive, gamma, variant, hand_length)
        self._start_online(method, feedback, gamma)
        self._index = np.array([OBSERVATION_JOINTS.index(j) for j in window.joints], dtype=np.int64)
        self._frames: deque[tuple[int, np.ndarray]] = deque(maxlen=int(np.ceil(KEPT_S * stream_rate_hz)))
        self._made: dict[int, tuple[float, np.ndarray]] = {}  # grid frame -> (stream time, forecast)
        self._history: np.ndarray | None = None
        self._lock = threading.Lock()

    def grid(self, time_s: float) -> int:
        """The stream grid frame of a stream time in seconds."""
        return int(round(float(time_s) * self.stream_rate_hz))

    def observe(self, observation: HumanObservation) -> None:
        """Keep one streamed frame (its 7 forecast joints; NaN where a joint was missing)."""
        joints = np.asarray(observation.joints, dtype=np.float32)[self._index]
        joints[np.asarray(observation.missing, dtype=bool)[self._index]] = np.nan
        if self.aci is None:
            return  # fixed radii need no truth
        grid = self.grid(observation.time_s)
        with self._lock:
            if not self._frames or grid > self._frames[-1][0]:
                self._frames.append((grid, joints))

    def issue(self, history: StreamHistory, joints: np.ndarray) -> np.ndarray:
        """Radii ``(T_fut, P)`` metres for the forecast ``joints (T_fut, 7, 3)`` made from ``history``.

        First learns from every truth that the stream delivered up to the history's frame.
        """
        grid = self.grid(history.time_s)
        with self._lock:
            self._made[grid] = (float(history.time_s), np.asarray(joints, dtype=np.float32))
            self._history = np.asarray(history.world, dtype=np.float32)[None]
            radii = self.radii(grid)
            pending = {made for made, _ in self._pending}
            for old in [k for k in self._made if k not in pending]:
                del self._made[old]
        return radii

    def _histories(self, frame: int) -> np.ndarray:
        assert self._history is not None  # issue() sets the forecast's own history first
        return self._history

    def _forecasts(self, frames: np.ndarray) -> np.ndarray:
        return np.stack([self._made[int(k)][1] for k in frames])

    def _truths(self, frames: np.ndarray) -> np.ndarray:
        """Streamed truths ``(m, T_fut, 7, 3)``; steps past the newest frame hold it (never read)."""
        if not self._frames:
            return np.full((len(frames), self.horizon, len(self._index), 3), np.nan, np.float32)
        grids = np.array([g for g, _ in self._frames], dtype=np.int64)
        track = np.full((grids[-1] - grids[0] + 1, len(self._index), 3), np.nan, np.float32)
        track[grids - grids[0]] = np.stack([j for _, j in self._frames])
        offsets = np.arange(1, self.horizon + 1) / self.model_rate_hz
        times = np.array([self._made[int(k)][0] for k in frames])[:, None] + offsets[None, :]
        f = np.clip(times * self.stream_rate_hz, float(grids[0]), float(grids[-1])) - grids[0]
        return interpolate_frames(track, f).astype(np.float32)

    def summary(self) -> dict[str, Any]:
        """As :meth:`~manicast.sim.forecasts.RiskBound.summary` (for adaptive: the miss rate so far)."""
        with self._lock:
            out = super().summary()
        if self.aci is not None:
            out.update({"online_method": self.method, "feedback": self.feedback})
        return out


def live_risk_bound(
    config: ClosedLoopConfig, forecaster: Any, stream_rate_hz: float = MOCAP_RATE_HZ
) -> LiveRiskBound | None:
    """The run's live bound from ``config``'s risk fields, or None when ``config.alpha`` is None.

    The calibration is the forecaster's by name (as offline,
    :func:`~manicast.sim.rollout.risk_bound`), loaded once per process.

    Raises:
        ValueError: for an occupancy forecaster (WORST), a forecaster that no calibration names
            (naming it and the directories), or an alpha a split-conformal calibration lacks.
    """
    if config.alpha is None:
        return None
    name = str(getattr(forecaster, "name", type(forecaster).__name__))
    if is_occupancy(forecaster):
        raise ValueError(f"--alpha: forecaster {name!r} gives occupancy, not a pose forecast: no risk bound")
    calibrations = cached_calibrations(config.calibrations)
    calibration = calibrations.get(name)
    if calibration is None:
        raise ValueError(
            f"--alpha {config.alpha:g}: no calibration of forecaster {name!r} in --calibration "
            f"{list(config.calibrations)} (calibrated: {sorted(calibrations)}); run manicast calibrate "
            f"--forecaster {name}"
        )
    if not config.adaptive and not any(abs(a - config.alpha) < 1e-9 for a in calibration.alphas):
        raise ValueError(
            f"--alpha {config.alpha:g}: the calibration of {name!r} has the levels "
            f"{list(calibration.alphas)} (use one, or --adaptive)"
        )
    quantile = config.online_method == "quantile"
    return LiveRiskBound(
        calibration,
        config.alpha,
        config.adaptive,
        config.quantile_step if quantile else config.aci_gamma,
        config.risk_variant,
        method=config.online_method,
        feedback=config.online_feedback,
        stream_rate_hz=stream_rate_hz,
    )
