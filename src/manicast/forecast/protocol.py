"""The one interface every forecaster implements, and its world-frame wrapper.

A forecaster maps an observed history ``(B, T_hist, J, 3)`` (25 Hz, waist-relative metres, the frame
of :func:`manicast.data.windows.to_local`) to a future ``(B, T_fut, J, 3)`` in the same frame. NumPy
float32 in and out, so that the planner never needs to import torch. :class:`WorldForecaster`
adds the frame change for callers that hold world-frame positions (the closed loop).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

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


def check_history(history: np.ndarray, frames: int | None = None, joints: int | None = None) -> np.ndarray:
    """Validate a ``(B, T_hist, J, 3)`` history and return it as float32 (no copy when possible).

    Raises:
        ValueError: naming the shape, or the first non-finite entry.
    """
    arr = np.asarray(history, dtype=np.float32)
    if arr.ndim != 4 or arr.shape[-1] != 3:
        raise ValueError(f"history must be (B, T_hist, J, 3) metres (got shape {arr.shape})")
    if frames is not None and arr.shape[1] != frames:
        raise ValueError(f"history must have {frames} frames (got shape {arr.shape})")
    if joints is not None and arr.shape[2] != joints:
        raise ValueError(f"history must have {joints} joints (got shape {arr.shape})")
    if not np.isfinite(arr).all():
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise ValueError(f"history has a non-finite value at index {bad}: {arr[bad]!r}")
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

    def forecast(self, history_world: np.ndarray, waist_world: np.ndarray) -> np.ndarray:
        """Forecast in the world frame.

        Args:
            history_world: ``(B, T_hist, J, 3)`` world positions in metres (joint order of
                :data:`manicast.skeleton.FORECAST_JOINTS`).
            waist_world: ``(B, 3)`` world position in metres of the waist reference at the last
                observed frame.

        Returns:
            ``(B, T_fut, J, 3)`` float32 world positions in metres.
        """
        local, origin, rotation = to_local(history_world, waist_world, self.heading)
        return to_world(self.forecaster.forecast(local), origin, rotation)
