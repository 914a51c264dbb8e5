"""The calibration record: a forecaster's split-conformal radii, what they were fitted on, its files.

:class:`Calibration` is what every user of the radii holds (``eval forecast``, ``eval plan``, the
closed loop, the live runtime): radii per level, variant and group (:meth:`Calibration.radii`, times
``sigma(history)`` for normalised scores), the online methods started from its scores
(:meth:`Calibration.online`), and its two files, ``calibration.json`` and ``radii.npz``
(:meth:`Calibration.save`, :meth:`Calibration.load`, :func:`load_calibrations`). How the radii are
fitted is :mod:`~manicast.forecast.conformal.split`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from manicast.conventions import MODEL_RATE_HZ
from manicast.forecast.conformal.online import (
    QUANTILE_STEP,
    AdaptiveConformal,
    OnlineConformal,
    QuantileTracker,
    check_online,
)
from manicast.forecast.conformal.scores import (
    RECENT_INTERVALS,
    SIGMA_FEATURES,
    VARIANTS,
    history_features,
    level_key,
    nonconformity,
    sigma_of,
)

#: File names of a saved calibration.
CALIBRATION_JSON = "calibration.json"
RADII_NPZ = "radii.npz"
#: Format version of a saved calibration.
FORMAT_VERSION = 1


@dataclass
class GroupCalibration:
    """Radii of one group of windows.

    Attributes:
        marginal: ``(A, T_fut, J)`` per-step-and-joint radii, metres, one per level.
        scale: ``(T_fut, J)`` normaliser of the whole-horizon score, metres.
        whole_quantile: ``(A,)`` conformal quantile of the normalised whole-horizon score.
        windows: calibration windows of the marginal radii.
        episodes: episodes they come from.
        scale_windows: windows of the scale half (whole-horizon variant).
        quantile_windows: windows of the quantile half (whole-horizon variant).
        independent_windows: non-overlapping windows among them (see :func:`independent_windows`).
        scores: ``(n, T_fut, J)`` the marginal calibration scores, metres (kept for the adaptive
            version, which needs every quantile).
        whole_scores: ``(m,)`` normalised whole-horizon scores of the quantile half.
        sigma_coef: ``(T_fut, J, F)`` coefficients of the scale ``sigma(history)`` (normalised
            scores, :func:`fit_sigma`), or None (absolute scores). With it, ``marginal``,
            ``scores`` and the whole-horizon radii are in units of ``sigma``, ``scale`` is ones and
            ``windows`` counts the quantile half.
        mean_sigma: ``(T_fut, J)`` mean ``sigma`` over the quantile half, metres (normalised only).
    """

    marginal: np.ndarray
    scale: np.ndarray
    whole_quantile: np.ndarray
    windows: int
    episodes: int
    scale_windows: int
    quantile_windows: int
    independent_windows: int
    scores: np.ndarray
    whole_scores: np.ndarray
    sigma_coef: np.ndarray | None = None
    mean_sigma: np.ndarray | None = None

    def whole_horizon(self) -> np.ndarray:
        """``(A, T_fut, J)`` whole-horizon radii, metres (units of ``sigma`` for normalised scores)."""
        return self.whole_quantile[:, None, None] * self.scale[None]

    def mean_radii(self, index: int, variant: str = "marginal") -> np.ndarray:
        """``(T_fut, J)`` radii in metres at level ``index``, averaged over the calibration windows."""
        radii = self.marginal[index] if variant == "marginal" else self.whole_horizon()[index]
        return radii if self.mean_sigma is None else radii * self.mean_sigma


@dataclass
class Calibration:
    """Split-conformal radii of one forecaster, and what they were calibrated on.

    Attributes:
        alphas: miss levels, ascending.
        groups: ``"all"`` and (when the data have any) ``"transition"`` -> :class:`GroupCalibration`.
        rate_hz: model rate of the horizon steps (step ``t`` is ``(t + 1) / rate_hz`` s ahead).
        info: provenance: data, split, forecaster, stride, counts.
    """

    alphas: tuple[float, ...]
    groups: dict[str, GroupCalibration]
    rate_hz: float = MODEL_RATE_HZ
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def forecaster(self) -> str:
        """Name of the calibrated forecaster."""
        return str(self.info.get("forecaster", ""))

    @property
    def horizon(self) -> int:
        """T_fut."""
        return int(self.groups["all"].scale.shape[0])

    @property
    def hand_length(self) -> float | None:
        """Hand length of the scored hand tips, metres (None: the seven joints only)."""
        value = self.info.get("hand_length_m")
        return None if value is None else float(value)

    @property
    def score(self) -> str:
        """``"absolute"`` (radii in metres) or ``"normalized"`` (radii ``q * sigma(history)``)."""
        return "absolute" if self.groups["all"].sigma_coef is None else "normalized"

    def sigma(self, history: np.ndarray, group: str = "all") -> np.ndarray:
        """The scale ``(N, T_fut, P)`` metres of histories ``(N, T_hist, 7, 3)`` (normalised scores).

        Raises:
            ValueError: for a calibration with absolute scores.
        """
        coef = self._group(group).sigma_coef
        if coef is None:
            raise ValueError(
                f"calibration of {self.forecaster!r}: absolute scores have no scale sigma(history)"
            )
        return sigma_of(coef, history_features(history, self.hand_length, self.rate_hz))

    def _group(self, group: str) -> GroupCalibration:
        if group not in self.groups:
            raise ValueError(
                f"calibration of {self.forecaster!r}: no group {group!r} (groups: {sorted(self.groups)})"
            )
        return self.groups[group]

    def scores(self, forecast: np.ndarray, future: np.ndarray) -> np.ndarray:
        """Scores ``(N, T_fut, P)`` of forecasts ``(N, T_fut, 7, 3)`` against truths, as calibrated.

        ``P`` is 7, or 9 when the calibration scores the hand tips (:func:`nonconformity`).
        """
        return nonconformity(forecast, future, self.hand_length)

    def _index(self, alpha: float) -> int:
        for i, a in enumerate(self.alphas):
            if abs(a - alpha) < 1e-9:
                return i
        raise ValueError(
            f"calibration of {self.forecaster!r}: alpha={alpha:g} was not calibrated "
            f"(levels: {[level_key(a) for a in self.alphas]})"
        )

    def radii(
        self, alpha: float, variant: str = "marginal", group: str = "all", history: np.ndarray | None = None
    ) -> np.ndarray:
        """``(T_fut, P)`` radii in metres at one calibrated level.

        ``P`` points: the 7 joints, then the 2 hand tips when :attr:`hand_length` is set. With
        normalised scores the radii are ``q * sigma(history)``: ``history`` ``(T_hist, 7, 3)`` gives
        ``(T_fut, P)``, ``(N, T_hist, 7, 3)`` gives ``(N, T_fut, P)`` (ignored for absolute scores).

        Raises:
            ValueError: for an uncalibrated level, an unknown variant, a missing group, or
                normalised scores without a history.
        """
        if variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS} (got {variant!r})")
        g = self._group(group)
        i = self._index(alpha)
        radii = g.marginal[i] if variant == "marginal" else g.whole_horizon()[i]
        if g.sigma_coef is None:
            return radii
        if history is None:
            raise ValueError(
                f"calibration of {self.forecaster!r}: normalized scores: radii need the observed "
                f"history (T_hist, 7, 3) or (N, T_hist, 7, 3)"
            )
        hist = np.asarray(history, dtype=np.float64)
        single = hist.ndim == 3
        out = radii[None] * self.sigma(hist[None] if single else hist, group)
        return out[0] if single else out

    def adaptive(
        self,
        alpha: float,
        gamma: float = 0.005,
        variant: str = "marginal",
        group: str = "all",
        max_radius: float = math.inf,
    ) -> AdaptiveConformal:
        """An :class:`AdaptiveConformal` started from this calibration's scores at target ``alpha``."""
        if variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS} (got {variant!r})")
        g = self.groups[group]
        if variant == "marginal":
            return AdaptiveConformal(g.scores, alpha, gamma, max_radius=max_radius)
        return AdaptiveConformal(g.whole_scores, alpha, gamma, scale=g.scale, max_radius=max_radius)

    def online(
        self,
        alpha: float,
        method: str = "aci",
        step: float | None = None,
        variant: str = "marginal",
        group: str = "all",
        max_radius: float = math.inf,
    ) -> OnlineConformal:
        """An online method (:data:`ONLINE_METHODS`) started from this calibration's scores.

        Args:
            alpha: target miss level.
            method: ``"aci"`` (:class:`AdaptiveConformal`, ``step`` is ``gamma``, default 0.005) or
                ``"quantile"`` (:class:`QuantileTracker`, default :data:`QUANTILE_STEP`).
            step: the method's step size.
            variant: ``"marginal"`` or ``"whole_horizon"``.
            group: calibration group.
            max_radius: cap of the issued radii, metres.
        """
        check_online(method, "horizon", variant)
        if method == "aci":
            return self.adaptive(alpha, 0.005 if step is None else step, variant, group, max_radius)
        g = self._group(group)
        eta = QUANTILE_STEP if step is None else step
        if variant == "marginal":
            return QuantileTracker(g.scores, alpha, eta, max_radius=max_radius)
        return QuantileTracker(g.whole_scores, alpha, eta, scale=g.scale, max_radius=max_radius)

    # ----------------------------------------------------------------------------- files
    def save(self, out_dir: str | Path) -> dict[str, Path]:
        """Write ``calibration.json`` and ``radii.npz`` into ``out_dir``; returns the paths."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, np.ndarray] = {"alphas": np.asarray(self.alphas)}
        summary: dict[str, Any] = {}
        for name, g in self.groups.items():
            arrays[f"{name}/marginal"] = g.marginal
            arrays[f"{name}/scale"] = g.scale
            arrays[f"{name}/whole_quantile"] = g.whole_quantile
            arrays[f"{name}/scores"] = g.scores.astype(np.float32)
            arrays[f"{name}/whole_scores"] = g.whole_scores
            if g.sigma_coef is not None and g.mean_sigma is not None:
                arrays[f"{name}/sigma_coef"] = g.sigma_coef
                arrays[f"{name}/mean_sigma"] = g.mean_sigma
            summary[name] = {
                "windows": g.windows,
                "episodes": g.episodes,
                "scale_windows": g.scale_windows,
                "quantile_windows": g.quantile_windows,
                "independent_windows": g.independent_windows,
                "radii_m": {
                    level_key(a): {
                        "marginal_mean": float(g.mean_radii(i).mean()),
                        "marginal_final_step_max": float(g.mean_radii(i)[-1].max()),
                        "whole_horizon_mean": float(g.mean_radii(i, "whole_horizon").mean()),
                    }
                    for i, a in enumerate(self.alphas)
                },
            }
        meta = {
            "format_version": FORMAT_VERSION,
            "method": _METHODS[self.score],
            **self._score_meta(),
            "alphas": [level_key(a) for a in self.alphas],
            "rate_hz": self.rate_hz,
            "horizon": self.horizon,
            "groups": summary,
            **self.info,
        }
        paths = {"json": out / CALIBRATION_JSON, "arrays": out / RADII_NPZ}
        paths["json"].write_text(json.dumps(meta, indent=1), encoding="utf-8")
        np.savez_compressed(paths["arrays"], **arrays)  # type: ignore[arg-type]  # numpy's stub matches **kwds to allow_pickle
        return paths

    def _score_meta(self) -> dict[str, Any]:
        """The score's entries of ``calibration.json`` (none for absolute scores: files as before)."""
        if self.score == "absolute":
            return {}
        return {
            "score": self.score,
            "sigma_features": list(SIGMA_FEATURES),
            "recent_intervals": RECENT_INTERVALS,
        }

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        """Read a calibration directory written by :meth:`save` (or its ``calibration.json``).

        Raises:
            FileNotFoundError: when a file is missing; ValueError for a bad file.
        """
        path = Path(path)
        folder = path.parent if path.name == CALIBRATION_JSON else path
        meta_path, arrays_path = folder / CALIBRATION_JSON, folder / RADII_NPZ
        for p in (meta_path, arrays_path):
            if not p.is_file():
                raise FileNotFoundError(f"{p}: no such calibration file (write one with manicast calibrate)")
        try:
            meta = json.loads(meta_path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as err:
            raise ValueError(f"{meta_path}: not valid JSON ({err})") from None
        if meta.get("format_version") != FORMAT_VERSION:
            raise ValueError(
                f"{meta_path}: format_version: expected {FORMAT_VERSION} (got {meta.get('format_version')!r})"
            )
        with np.load(arrays_path) as data:
            arrays = {k: data[k] for k in data.files}
        alphas = tuple(float(a) for a in arrays["alphas"])
        groups = {}
        for name, counts in meta["groups"].items():
            groups[name] = GroupCalibration(
                marginal=arrays[f"{name}/marginal"],
                scale=arrays[f"{name}/scale"],
                whole_quantile=arrays[f"{name}/whole_quantile"],
                windows=int(counts["windows"]),
                episodes=int(counts["episodes"]),
                scale_windows=int(counts["scale_windows"]),
                quantile_windows=int(counts["quantile_windows"]),
                independent_windows=int(counts["independent_windows"]),
                scores=arrays[f"{name}/scores"].astype(np.float64),
                whole_scores=arrays[f"{name}/whole_scores"],
                sigma_coef=arrays.get(f"{name}/sigma_coef"),
                mean_sigma=arrays.get(f"{name}/mean_sigma"),
            )
        skip = {"format_version", "method", "alphas", "rate_hz", "horizon", "groups", "score"}
        skip |= {"sigma_features", "recent_intervals"}
        info = {k: v for k, v in meta.items() if k not in skip}
        return cls(alphas, groups, float(meta["rate_hz"]), info)


_METHODS = {
    "absolute": "split conformal; scores = L2 error per step and joint (metres)",
    "normalized": (
        "split conformal, normalised scores: L2 error / sigma(history) per step and point; "
        "sigma fitted on one half of the episodes, quantiles on the other; radii in units of sigma"
    ),
}


def load_calibrations(paths: Sequence[str | Path]) -> dict[str, Calibration]:
    """Calibrations by forecaster name from calibration directories.

    Each path is a directory written by ``manicast calibrate`` or a directory of such directories.

    Raises:
        FileNotFoundError: a path holds no calibration; ValueError: two calibrations of one name.
    """
    out: dict[str, Calibration] = {}
    for path in paths:
        path = Path(path)
        if (path / CALIBRATION_JSON).is_file() or path.name == CALIBRATION_JSON:
            found = [path]
        else:
            found = sorted(p.parent for p in path.glob(f"*/{CALIBRATION_JSON}"))
        if not found:
            raise FileNotFoundError(f"{path}: --calibration: no {CALIBRATION_JSON} here or one level below")
        for folder in found:
            cal = Calibration.load(folder)
            if cal.forecaster in out:
                raise ValueError(f"{folder}: a second calibration of forecaster {cal.forecaster!r}")
            out[cal.forecaster] = cal
    return out
