"""The simulation clock: two rates on one integer time base, so the closed loop is exact.

The human partner is replayed (and forecast) at 120 Hz and the MPC runs at 50 Hz. Floating-point
time stamps of two rates drift and tie unpredictably, which would make "the newest forecast at this
MPC step" depend on rounding. The clock therefore counts integer *ticks* at the least common
multiple of the rates (600 Hz for 120 and 50): human frame ``k`` is tick ``5 k``, MPC step ``m`` is
tick ``12 m``. When both fall on the same tick the human frame (and its forecast) comes first, so
an MPC step always sees the forecast made at the latest frame at or before it.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from fractions import Fraction

from manicast.conventions import MPC_RATE_HZ

#: Event kinds, in the order they are processed when they share a tick.
HUMAN_FRAME = "human_frame"
MPC_STEP = "mpc_step"


@dataclass(frozen=True)
class ClockConfig:
    """Rates of the closed loop.

    Attributes:
        human_rate_hz: playback and forecast rate in Hz (CoMaD: 120).
        mpc_rate_hz: control rate in Hz (the paper: 50).
    """

    human_rate_hz: int = 120
    mpc_rate_hz: int = int(MPC_RATE_HZ)

    def __post_init__(self) -> None:
        for name in ("human_rate_hz", "mpc_rate_hz"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"ClockConfig.{name} must be a positive integer of Hz (got {value!r})")

    @property
    def tick_hz(self) -> int:
        """Rate of the integer time base: the least common multiple of both rates."""
        return math.lcm(self.human_rate_hz, self.mpc_rate_hz)


class SimClock:
    """Integer-tick clock of the closed loop (see the module docstring).

    Args:
        config: the two rates.
    """

    def __init__(self, config: ClockConfig | None = None) -> None:
        self.config = config or ClockConfig()
        self.tick_hz = self.config.tick_hz
        self.human_ticks = self.tick_hz // self.config.human_rate_hz
        self.mpc_ticks = self.tick_hz // self.config.mpc_rate_hz

    @property
    def mpc_dt(self) -> float:
        """MPC period in seconds."""
        return 1.0 / self.config.mpc_rate_hz

    def seconds(self, tick: int) -> float:
        """Time of a tick in seconds."""
        return tick / self.tick_hz

    def mpc_time(self, step: int) -> float:
        """Time of MPC step ``step`` in seconds."""
        return self.seconds(step * self.mpc_ticks)

    def frame_time(self, frame: int) -> float:
        """Time of human frame ``frame`` in seconds."""
        return self.seconds(frame * self.human_ticks)

    def latest_frame(self, step: int) -> int:
        """Index of the newest human frame at or before MPC step ``step`` (exact integer arithmetic)."""
        return (step * self.mpc_ticks) // self.human_ticks

    def num_mpc_steps(self, num_frames: int) -> int:
        """MPC steps whose newest frame lies inside a recording of ``num_frames`` frames."""
        if num_frames < 1:
            return 0
        last_tick = (num_frames - 1) * self.human_ticks
        return last_tick // self.mpc_ticks + 1

    def events(self, num_frames: int) -> Iterator[tuple[int, str, int]]:
        """All events of a recording, in processing order.

        Args:
            num_frames: human frames of the recording.

        Yields:
            ``(tick, kind, index)``: the tick, :data:`HUMAN_FRAME` or :data:`MPC_STEP`, and the
            frame or step index. On a shared tick the human frame comes first.
        """
        steps = self.num_mpc_steps(num_frames)
        frame = step = 0
        while frame < num_frames or step < steps:
            ft, st = frame * self.human_ticks, step * self.mpc_ticks
            if step >= steps or (frame < num_frames and ft <= st):
                yield ft, HUMAN_FRAME, frame
                frame += 1
            else:
                yield st, MPC_STEP, step
                step += 1

    def ratio(self) -> Fraction:
        """Human frames per MPC step (12/5 = 2.4 for 120 and 50 Hz)."""
        return Fraction(self.config.human_rate_hz, self.config.mpc_rate_hz)
