"""Rates and task names: the one place they are defined.

Every part of the pipeline runs on a few fixed clocks (the paper's system, Sec. 4): motion capture
and the human playback at 120 Hz, the forecaster's frames at 25 Hz (10 observed -> 25 forecast, one
second), the MPC at 50 Hz. The three CoMaD tasks are named as the release's directories name them;
the command line also takes the short names in :data:`TASK_ALIASES`.
"""

from __future__ import annotations

from typing import Final

#: Motion capture (CoMaD's OptiTrack) and the closed loop's human playback, Hz.
MOCAP_RATE_HZ: Final[float] = 120.0
#: The forecaster's frame rate, Hz: histories and forecasts are sampled at 25 Hz.
MODEL_RATE_HZ: Final[float] = 25.0
#: The MPC's control rate, Hz (STORM's 50 Hz).
MPC_RATE_HZ: Final[float] = 50.0
#: Observed frames at :data:`MODEL_RATE_HZ` (0.4 s): every forecaster's input.
HISTORY_FRAMES: Final[int] = 10
#: Forecast frames at :data:`MODEL_RATE_HZ` (1 s): every forecaster's output.
HORIZON_FRAMES: Final[int] = 25

#: The CoMaD tasks, as the data's directories name them.
TASK_NAMES: Final[tuple[str, ...]] = ("reactive_stirring", "handover", "table_setting")
#: Every accepted spelling (after lower-casing and ``-`` -> ``_``) -> the data's task name.
TASK_ALIASES: Final[dict[str, str]] = {
    "reactive_stirring": "reactive_stirring",
    "stirring": "reactive_stirring",
    "handover": "handover",
    "handovers": "handover",
    "table_setting": "table_setting",
    "tableset": "table_setting",
}
#: The short names the command line shows.
TASK_CLI_NAMES: Final[tuple[str, ...]] = ("stirring", "handover", "table_setting")


def canonical_task(name: str) -> str:
    """The data's task name (``reactive_stirring``, ``handover``, ``table_setting``) of any accepted spelling.

    Raises:
        ValueError: naming the unknown task and the accepted names.
    """
    key = str(name).strip().lower().replace("-", "_")
    if key not in TASK_ALIASES:
        raise ValueError(f"unknown task {name!r}; expected one of {sorted(TASK_ALIASES)}")
    return TASK_ALIASES[key]
