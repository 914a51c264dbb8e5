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

Risk-bounded planning (:class:`RiskBound`): a pose forecast can carry calibrated radii per step and
joint (:mod:`manicast.forecast.conformal`), fixed (split conformal at a level ``alpha``) or adapted
online (adaptive conformal inference or quantile tracking: the truth of the forecast made at
frame ``k`` is known at frame ``k + T_fut * 120 / 25``, 1 s later, and updates the level; with
per-step feedback the truth of step ``h`` updates that step from frame ``k + (h + 1) * 120 / 25``).
A calibration with normalised scores gives each forecast the radii ``q * sigma(history)``, its scale
computed from the partner's observed history up to that frame only (the 0.4 s the forecaster saw).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, TypeGuard

import numpy as np

from manicast.forecast.conformal import AdaptiveConformal, QuantileTracker, check_online
from manicast.forecast.protocol import Forecaster, WorldForecaster
from manicast.planner.human import HumanForecast, WorstOccupancy
from manicast.robot.human_model import HumanBodyConfig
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


class OccupancyForecaster(Protocol):
    """What :func:`is_occupancy` recognises (WORST): shoulder spheres instead of a pose forecast."""

    def occupancy(self, history: np.ndarray) -> tuple[Any, Any]:
        """``(centres (B, 2, 3), radius (B,))`` array-likes in metres for a ``(B, T_hist, J, 3)`` history."""
        ...


def is_occupancy(forecaster: Any) -> TypeGuard[OccupancyForecaster]:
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

    def planner_input(
        self, frame: int, radii: np.ndarray | None = None, radius_segments: int = 5
    ) -> HumanForecast | WorstOccupancy:
        """What the planner gets for the forecast made at ``frame`` (with calibrated ``radii (T_fut, J)``)."""
        if self.occupancy is not None:
            centres, radii_w = self.occupancy
            return WorstOccupancy(centres[frame], np.full(centres.shape[1], radii_w[frame]))
        return HumanForecast(self.joints[frame], self.waist[frame], self.rate_hz, radii, radius_segments)


#: Largest radius the adaptive version hands the planner, metres (the level may ask for more).
MAX_PLANNING_RADIUS: float = 1.0


class RiskBound:
    """Calibrated radii for the planner during one closed-loop run, split or adaptive.

    Args:
        calibration: a :class:`~manicast.forecast.conformal.Calibration` of the track's forecaster.
        alpha: miss level (must be calibrated for split conformal; any in (0, 1) for adaptive).
        playback: the replayed partner (the truth of each forecast).
        track: the forecasts.
        adaptive: adapt the radii online instead of fixed radii.
        gamma: the online method's step size (ACI's gamma, or the quantile tracker's step).
        variant: ``"marginal"`` or ``"whole_horizon"`` radii.
        hand_length: the planner's hand length, metres (default: ``HumanBodyConfig``'s); a
            calibration with hand tips must have been calibrated with the same length.
        method: online method, ``"aci"`` (Gibbs and Candes 2021) or ``"quantile"`` (quantile
            tracking, Angelopoulos et al. 2023), see :mod:`manicast.forecast.conformal`.
        feedback: ``"horizon"``: a forecast's whole truth is used once all of it exists (1 s,
            ``T_fut * 120 / 25`` frames, later); ``"per_step"``: step ``h``'s truth is used from the
            first frame at or after ``k + (h + 1) * 120 / 25`` (the frame that makes it: the pose
            at that time interpolates the frames around it), for a forecast made at frame ``k``.
            The offline replay :func:`~manicast.forecast.conformal.adaptive_coverage` applies the
            same rule.

    With normalised scores (``calibration.score == "normalized"``) the radii of the forecast made
    at frame ``k`` are ``q * sigma(history_k)`` (split) or the adaptive threshold times
    ``sigma(history_k)`` (ACI on the normalised score), ``history_k`` the playback's
    ``(T_hist, 7, 3)`` history ending at ``k``: nothing after frame ``k`` is read.

    Raises:
        ValueError: for a calibration whose hand tips were calibrated with another hand length.
    """

    def __init__(
        self,
        calibration: Any,
        alpha: float,
        playback: Playback,
        track: ForecastTrack,
        adaptive: bool = False,
        gamma: float = 0.005,
        variant: str = "marginal",
        hand_length: float | None = None,
        method: str = "aci",
        feedback: str = "horizon",
    ) -> None:
        self.playback, self.track = playback, track
        ratio = playback.rate_hz / playback.model_rate_hz
        self._setup(calibration, alpha, ratio, playback.horizon, adaptive, gamma, variant, hand_length)
        self._start_online(method, feedback, gamma)

    def _setup(
        self,
        calibration: Any,
        alpha: float,
        ratio: float,
        horizon: int,
        adaptive: bool,
        gamma: float,
        variant: str,
        hand_length: float | None,
    ) -> None:
        """The level, the feedback delays (``ratio``: stream frames per model step) and the checks."""
        planner_hand = HumanBodyConfig().hand_length if hand_length is None else float(hand_length)
        tips = calibration.hand_length
        if tips is not None and abs(tips - planner_hand) > 1e-9:
            raise ValueError(
                f"calibration of {calibration.forecaster!r}: hand_length_m={tips!r} differs from the "
                f"planner's hand_length={planner_hand!r} (recalibrate with --hand-length {planner_hand})"
            )
        self.calibration = calibration
        self.alpha, self.adaptive, self.variant = float(alpha), bool(adaptive), variant
        self.delay_frames = int(round(horizon * ratio))
        #: Frames after a forecast at which each step's truth exists (per-step feedback).
        self.arrival = np.ceil(np.arange(1, horizon + 1) * ratio - 1e-9).astype(np.int64)

    def _start_online(self, method: str, feedback: str, gamma: float) -> None:
        """The online method's state (adaptive) or the fixed radii, and the empty bookkeeping."""
        check_online(method, feedback, self.variant)
        self.method, self.feedback = method, feedback
        calibration, alpha, adaptive, variant = self.calibration, self.alpha, self.adaptive, self.variant
        self.aci = (
            calibration.online(alpha, method, gamma, variant, max_radius=MAX_PLANNING_RADIUS)
            if adaptive
            else None
        )
        self.normalized = getattr(calibration, "score", "absolute") == "normalized"
        self.fixed: np.ndarray | None = (
            None if adaptive or self.normalized else calibration.radii(alpha, variant)
        )
        self._pending: list[tuple[int, np.ndarray]] = []
        self._steps_done: list[int] = []  # per-step feedback: steps of each pending forecast absorbed
        self.alphas: list[float] = []
        self.issued: list[float] = []

    def _histories(self, frame: int) -> np.ndarray:
        """The ``(1, T_hist, 7, 3)`` history the forecast made at ``frame`` saw (normalised scores)."""
        return self.playback.histories([frame])

    def _truths(self, frames: np.ndarray) -> np.ndarray:
        """Truths ``(m, T_fut, 7, 3)`` of the forecasts made at ``frames`` (only arrived steps are read)."""
        return self.playback.futures(frames)

    def _forecasts(self, frames: np.ndarray) -> np.ndarray:
        """The forecasts ``(m, T_fut, 7, 3)`` made at ``frames``."""
        return self.track.joints[frames]

    def radii(self, frame: int) -> np.ndarray:
        """Radii ``(T_fut, J)`` metres for the forecast made at ``frame``; learns from truths that arrived."""
        history = self._histories(frame) if self.normalized else None
        if self.aci is None:
            if history is not None:
                radii = self.calibration.radii(self.alpha, self.variant, history=history[0])
            else:
                assert self.fixed is not None  # absolute scores without ACI: __init__ set the radii
                radii = self.fixed
        else:
            if self.feedback == "horizon":
                self._absorb_whole(frame)
            else:
                self._absorb_steps(frame)
            scale = None if history is None else self.calibration.sigma(history)[0]
            radii = self.aci.radii(scale=scale)
            if not self._pending or self._pending[-1][0] != frame:  # each forecast counts once
                self._pending.append((frame, radii))
                self._steps_done.append(0)
            self.alphas.append(self._level())
        self.issued.append(float(np.mean(radii[-1])))
        return radii

    def _absorb_whole(self, frame: int) -> None:
        """Update with every pending forecast whose whole truth exists at ``frame``."""
        assert self.aci is not None
        while self._pending and self._pending[0][0] + self.delay_frames <= frame:
            issued, used = self._pending.pop(0)
            self._steps_done.pop(0)
            truth = self._truths(np.array([issued]))
            if np.isfinite(truth).all():  # a live truth across a hole in the stream is skipped
                score = self.calibration.scores(self._forecasts(np.array([issued])), truth)[0]
                self.aci.update(score, used)

    def _absorb_steps(self, frame: int) -> None:
        """Update each step of the pending forecasts whose truth exists at ``frame`` (only those steps)."""
        assert self.aci is not None
        which: list[int] = []  # pending forecast of each newly arrived (forecast, step) truth
        steps: list[np.ndarray] = []
        for n, (made, _) in enumerate(self._pending):
            ready = int(np.searchsorted(self.arrival, frame - made, side="right"))
            if ready > self._steps_done[n]:
                which += [n] * (ready - self._steps_done[n])
                steps.append(np.arange(self._steps_done[n], ready))
                self._steps_done[n] = ready
        if which:
            h = np.concatenate(steps)
            issued = np.array([self._pending[n][0] for n in which])
            rows = np.arange(len(h))
            truth = self._truths(issued)[rows, h]  # (m, 7, 3): the arrived steps only
            forecast = self._forecasts(issued)[rows, h]
            used = np.stack([self._pending[n][1][s] for n, s in zip(which, h, strict=True)])
            ok = np.isfinite(truth).all(axis=(1, 2))  # a live truth across a hole in the stream is skipped
            if not ok.all():
                h, truth, forecast, used = h[ok], truth[ok], forecast[ok], used[ok]
            if h.size:
                score = self.calibration.scores(forecast[:, None], truth[:, None])[:, 0]
                self.aci.update_steps(h, score, used)
        keep = [n for n, done in enumerate(self._steps_done) if done < len(self.arrival)]
        self._pending = [self._pending[n] for n in keep]
        self._steps_done = [self._steps_done[n] for n in keep]

    def _level(self) -> float:
        """The online state's mean: ACI's level, or the tracker's threshold (score units)."""
        assert self.aci is not None
        if isinstance(self.aci, QuantileTracker):
            return float(np.mean(self.aci.q_t))
        assert isinstance(self.aci, AdaptiveConformal)
        return float(np.mean(self.aci.alpha_t))

    def summary(self) -> dict[str, Any]:
        """What the run used: level, variant, mean radius at 1 s, and the ACI trajectory's ends."""
        out: dict[str, Any] = {
            "alpha": self.alpha,
            "adaptive": self.adaptive,
            "variant": self.variant,
            **({"score": "normalized"} if self.normalized else {}),
            "mean_radius_1s_m": float(np.mean(self.issued)) if self.issued else None,
        }
        if self.aci is not None:
            out.update(
                {
                    "aci_updates": self.aci.updates,
                    "aci_miss_rate": self.aci.miss_rate,
                    "alpha_final": self.alphas[-1] if self.alphas else self.alpha,
                }
            )
            if self.method != "aci" or self.feedback != "horizon":  # the defaults' summary as before
                out.update({"online_method": self.method, "feedback": self.feedback})
                if self.method == "quantile":  # the tracker's state is a threshold, not a level
                    del out["alpha_final"]
                    out["threshold_final_mean"] = self.alphas[-1] if self.alphas else None
        return out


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
            track = playback.waist_histories(chunk) if world.needs_waist else None
            out = np.asarray(world.forecast(playback.histories(chunk), waist[chunk], track), np.float32)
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
