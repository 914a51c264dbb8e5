"""The one interface every forecaster implements, and its world-frame wrapper.

A forecaster maps an observed history ``(B, T_hist, J, 3)`` (25 Hz, waist-relative metres, the frame
of :func:`manicast.data.windows.to_local`) to a future ``(B, T_fut, J, 3)`` in the same frame. NumPy
float32 in and out, so that the planner never needs to import torch. :class:`WorldForecaster`
adds the frame change for callers that hold world-frame positions (the closed loop).

**The waist's own history** (optional). A forecaster whose ``needs_waist`` attribute is True (a
network trained with ``MLPConfig.waist_input``) also takes the waist reference's observed track,
``forecast(history, waist=...)`` with ``waist`` ``(B, T_hist, 3)`` metres in the same local frame
(:attr:`manicast.data.windows.WindowSet.waist`). Every other forecaster keeps the one-argument
``forecast(history)``; callers ask :func:`needs_waist` and pass the track only where it is wanted.
:class:`WorldForecaster` takes the world-frame waist track beside the history and does the frame
change for it too.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from manicast.data.plausibility import current_limits
from manicast.data.windows import HEADINGS, to_local, to_world


@runtime_checkable
class Forecaster(Protocol):
    """History in, future out, in the local (waist-relative) frame.

    Attributes:
        name: short name used in tables and JSON (``"cur"``, ``"cvm"``, ``"manicast"``, ...).
        heading: which local frame the forecaster expects, ``"none"`` (the paper's) or
            ``"canonical"`` (also rotated to face +x); see :data:`manicast.data.windows.HEADINGS`.
    """

    name: str
    heading: str

    def forecast(self, history: np.ndarray) -> np.ndarray:
        """Forecast the future.

        Args:
            history: ``(B, T_hist, J, 3)`` float32 observed positions in metres, local frame.

        Returns:
            ``(B, T_fut, J, 3)`` float32 forecast positions in metres, same frame.
        """
        ...


def needs_waist(forecaster: object) -> bool:
    """Whether ``forecaster`` takes the waist's history (``forecast(history, waist=...)``).

    True when it has a true ``needs_waist`` attribute; every forecaster without one takes the history
    alone (the :class:`Forecaster` protocol).
    """
    return bool(getattr(forecaster, "needs_waist", False))


def check_waist(waist: np.ndarray | None, history: np.ndarray, name: str = "waist") -> np.ndarray:
    """Validate the ``(B, T_hist, 3)`` waist track of a ``(B, T_hist, J, 3)`` history; float32.

    Raises:
        ValueError: ``waist`` is None, has another shape, or a non-finite or implausible coordinate.
    """
    if waist is None:
        raise ValueError(
            f"{name}: this forecaster takes the waist's history, (B, T_hist, 3) metres; none was given"
        )
    arr = np.asarray(waist, dtype=np.float32)
    expected = (*np.shape(history)[:2], 3)
    if arr.shape != expected:
        raise ValueError(
            f"{name} must be {expected} metres, the waist over the history (got shape {arr.shape})"
        )
    check_positions(arr, name)
    return arr


def check_positions(values: np.ndarray, name: str) -> None:
    """Refuse a non-finite or implausibly large coordinate in ``values`` (any shape, metres).

    The bound is the data readers' plausibility limit
    (:attr:`~manicast.data.plausibility.PlausibilityLimits.max_abs_position_m` of
    :func:`~manicast.data.plausibility.current_limits`, 100 m by default), the same number the
    planner refuses forecasts beyond (``ArmMPCConfig.max_human_coordinate_m``): a coordinate of
    1e30 m is a unit or frame error, not a person, and a forecast of it would only be refused later.

    Raises:
        ValueError: naming ``name``, the index and the value of the first offending entry.
    """
    arr = np.asarray(values)
    if arr.size == 0:
        return
    bound = current_limits().max_abs_position_m
    peak = np.abs(arr).max()
    if peak <= bound:  # False for NaN: a single pass for the usual, valid input
        return
    finite = np.isfinite(arr)
    if not finite.all():
        bad = tuple(int(i) for i in np.argwhere(~finite)[0])
        raise ValueError(f"{name} has a non-finite value at index {bad}: {arr[bad]!r}")
    bad = tuple(int(i) for i in np.argwhere(np.abs(arr) > bound)[0])
    raise ValueError(
        f"{name} has an implausible coordinate at index {bad}: {float(arr[bad]):.6g} m, beyond "
        f"{bound:g} m (PlausibilityLimits.max_abs_position_m; check units and frame: metres)"
    )


def check_history(history: np.ndarray, frames: int | None = None, joints: int | None = None) -> np.ndarray:
    """Validate a ``(B, T_hist, J, 3)`` history and return it as float32 (no copy when possible).

    Raises:
        ValueError: naming the shape, or the first non-finite entry or coordinate beyond the
            plausibility limit (see :func:`check_positions`).
    """
    arr = np.asarray(history, dtype=np.float32)
    if arr.ndim != 4 or arr.shape[-1] != 3:
        raise ValueError(f"history must be (B, T_hist, J, 3) metres (got shape {arr.shape})")
    if frames is not None and arr.shape[1] != frames:
        raise ValueError(f"history must have {frames} frames (got shape {arr.shape})")
    if joints is not None and arr.shape[2] != joints:
        raise ValueError(f"history must have {joints} joints (got shape {arr.shape})")
    check_positions(arr, "history")
    return arr


class WorldForecaster:
    """World-frame histories in, world-frame forecasts out, around any :class:`Forecaster`.

    Args:
        forecaster: the local-frame forecaster.
        heading: local frame to use; default the forecaster's own ``heading`` attribute
            (``"none"`` if it has none).
    """

    def __init__(self, forecaster: Forecaster, heading: str | None = None) -> None:
        heading = heading if heading is not None else getattr(forecaster, "heading", "none")
        if heading not in HEADINGS:
            raise ValueError(f"heading must be one of {HEADINGS} (got {heading!r})")
        self.forecaster = forecaster
        self.heading = heading
        self.name = forecaster.name

    @property
    def needs_waist(self) -> bool:
        """Whether :meth:`forecast` needs ``waist_history_world`` (the wrapped forecaster's)."""
        return needs_waist(self.forecaster)

    def forecast(
        self,
        history_world: np.ndarray,
        waist_world: np.ndarray,
        waist_history_world: np.ndarray | None = None,
    ) -> np.ndarray:
        """Forecast in the world frame.

        Args:
            history_world: ``(B, T_hist, J, 3)`` world positions in metres (joint order of
                :data:`manicast.skeleton.FORECAST_JOINTS`).
            waist_world: ``(B, 3)`` world position in metres of the waist reference at the last
                observed frame.
            waist_history_world: ``(B, T_hist, 3)`` world positions in metres of the waist reference
                over the history (its last frame is ``waist_world``); needed when the forecaster
                takes the waist's history (:attr:`needs_waist`), ignored otherwise.

        Returns:
            ``(B, T_fut, J, 3)`` float32 world positions in metres.

        Raises:
            ValueError: for a non-finite or implausible coordinate (see :func:`check_positions`), or
                a missing or misshapen ``waist_history_world`` when it is needed.
        """
        # In world coordinates: 1e30 m minus a waist of 1e30 m would look like a person in the local frame.
        check_positions(history_world, "history_world")
        check_positions(waist_world, "waist_world")
        local, origin, rotation = to_local(history_world, waist_world, self.heading)
        if not self.needs_waist:
            return to_world(self.forecaster.forecast(local), origin, rotation)
        track = check_waist(waist_history_world, history_world, "waist_history_world")
        # The history's frame (its shoulders fix the rotation): local = (world - origin) @ R.
        centred = track - np.asarray(origin, np.float32)[:, None, :]
        local_waist = np.einsum("btk,bkl->btl", centred, rotation).astype(np.float32)
        return to_world(self.forecaster.forecast(local, waist=local_waist), origin, rotation)  # type: ignore[call-arg]
