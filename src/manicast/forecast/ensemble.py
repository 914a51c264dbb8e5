"""A deep ensemble: the mean forecast of several forecasters (independently seeded networks).

Members trained from different seeds agree where the training data pinned the answer down and
disagree where they did not (motion unlike the training data); their mean keeps the agreed part and
shrinks the extrapolations that disagree. :class:`EnsembleForecaster` implements the
:class:`~manicast.forecast.protocol.Forecaster` protocol (mean of the members) and reports the
members' spread about that mean (:meth:`EnsembleForecaster.forecast_spread`).
:func:`load_ensemble` builds one from several checkpoint files (``manicast eval forecast --ensemble``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from manicast.forecast.protocol import Forecaster, check_history, needs_waist


@dataclasses.dataclass(frozen=True)
class EnsembleForecast:
    """An ensemble's forecast with its members'.

    Attributes:
        mean: ``(B, T_fut, J, 3)`` float32 metres, the mean of the members (the ensemble's forecast).
        spread: ``(B, T_fut, J)`` float32 metres, the root-mean-square distance of the members'
            positions from the mean, per window, frame and joint (0 where all members agree).
        members: ``(K, B, T_fut, J, 3)`` float32 metres, each member's forecast, in member order.
    """

    mean: np.ndarray
    spread: np.ndarray
    members: np.ndarray


class EnsembleForecaster:
    """The mean forecast of ``members`` (a :class:`~manicast.forecast.protocol.Forecaster`).

    Args:
        members: at least one forecaster, all in the same local frame (``heading``); every member gets
            the same history, so they must take the same number of frames and joints.
        name: name in tables and JSON.

    Raises:
        ValueError: no member, or members in different local frames (naming both).
    """

    def __init__(self, members: Sequence[Forecaster], name: str = "ensemble"):
        self.members = list(members)
        if not self.members:
            raise ValueError("EnsembleForecaster needs at least one member forecaster (got none)")
        headings = {getattr(m, "heading", "none") for m in self.members}
        if len(headings) > 1:
            raise ValueError(
                "EnsembleForecaster: members forecast in different local frames "
                f"(headings {sorted(headings)}: {[(m.name, m.heading) for m in self.members]})"
            )
        self.heading = headings.pop()
        self.name = name

    @property
    def needs_waist(self) -> bool:
        """Whether :meth:`forecast` needs ``waist``: when any member does (the others ignore it)."""
        return any(needs_waist(m) for m in self.members)

    def forecast_spread(self, history: np.ndarray, waist: np.ndarray | None = None) -> EnsembleForecast:
        """Every member's forecast of ``history``, their mean and their spread.

        Args:
            history: ``(B, T_hist, J, 3)`` float32 observed positions in metres, local frame.
            waist: ``(B, T_hist, 3)`` metres, the waist's history in the same frame; passed to the
                members that take it (:func:`~manicast.forecast.protocol.needs_waist`).

        Raises:
            ValueError: a bad history (from the members' own checks), or members whose forecasts have
                different shapes (naming them).
        """
        history = check_history(history)
        outs = []
        for m in self.members:
            out = m.forecast(history, waist=waist) if needs_waist(m) else m.forecast(history)  # type: ignore[call-arg]
            outs.append(np.asarray(out, dtype=np.float32))
        shapes = {o.shape for o in outs}
        if len(shapes) > 1:
            raise ValueError(
                f"{self.name}: members forecast different shapes "
                f"({[(m.name, o.shape) for m, o in zip(self.members, outs, strict=True)]})"
            )
        members = np.stack(outs)
        mean = members.mean(axis=0, dtype=np.float64).astype(np.float32)
        spread = np.sqrt(np.square(members - mean).sum(axis=-1).mean(axis=0)).astype(np.float32)
        return EnsembleForecast(mean=mean, spread=spread, members=members)

    def forecast(self, history: np.ndarray, waist: np.ndarray | None = None) -> np.ndarray:
        """``(B, T_hist, J, 3)`` metres -> ``(B, T_fut, J, 3)`` metres (float32), the members' mean."""
        return self.forecast_spread(history, waist).mean


def load_ensemble(
    paths: Sequence[str | Path],
    *,
    fast: bool = False,
    heading: str | None = None,
    name: str | None = None,
    expected: Mapping[str, Any] | None = None,
) -> EnsembleForecaster:
    """Several checkpoints as one :class:`EnsembleForecaster` (their mean forecast).

    Args:
        paths: checkpoint files (:func:`manicast.forecast.checkpoint.save_checkpoint`), at least one.
        fast: run each member through the fast inference path (as
            :func:`manicast.forecast.registry.load_forecaster`).
        heading: override the members' heading convention (default: their own, which must agree).
        expected: metadata fields every member must match (as ``load_forecaster``).
        name: name in tables (default ``"ensemble<K>:<first member's name>"``).

    Raises:
        ValueError: no path; a member that is not a usable checkpoint or disagrees with ``expected``
            (the member's own error, naming its file and field); members that disagree with the first
            on heading, history, horizon, joints or model rate (naming both files, the field and values).
        FileNotFoundError: a path that is not a file (naming it and its place in the list).
    """
    from manicast.forecast.checkpoint import read_metadata
    from manicast.forecast.registry import load_forecaster

    paths = [Path(p) for p in paths]
    if not paths:
        raise ValueError("load_ensemble: no checkpoint paths given (need at least one)")
    for i, p in enumerate(paths):
        if not p.is_file():
            raise FileNotFoundError(f"{p}: no such checkpoint file (ensemble member {i} of {len(paths)})")
    metas = [read_metadata(p) for p in paths]
    for field in ("heading", "history", "horizon", "joints", "model_rate_hz"):
        first = getattr(metas[0], field)
        for p, meta in zip(paths[1:], metas[1:], strict=True):
            if getattr(meta, field) != first:
                raise ValueError(
                    f"{p}: {field}: ensemble members must agree; {paths[0]} has {first!r}, "
                    f"this one {getattr(meta, field)!r}"
                )
    members = [
        load_forecaster(p, fast=fast, heading=heading, expected=dict(expected) if expected else None)
        for p in paths
    ]
    label = name or f"ensemble{len(members)}:{members[0].name}"
    return EnsembleForecaster(members, name=label)
