"""The two boundaries of a live run: where the human comes from and where the commands go.

The control loop (:class:`manicast.sim.loop.ControlLoop`, run live by :mod:`manicast.runtime.live`)
sees the world only through these protocols:

* a :class:`HumanSource` hands over :class:`HumanObservation` s, one per motion-capture frame, each
  stamped with the stream's own time in seconds (not the arrival time);
* an :class:`Arm` reports :class:`ArmState` (joint positions in rad, velocities in rad/s) and takes
  joint-position targets through :meth:`Arm.command`.

Implementations: :class:`manicast.runtime.natnet_source.NatNetHumanSource` (an OptiTrack NatNet
stream), :class:`manicast.sim.playback.PlaybackSource` (a recorded partner),
:class:`manicast.runtime.franka_arm.FrankaArm` (a Franka FR3 over libfranka) and
:class:`manicast.sim.arm.KinematicArm` (the simulated arm). Shapes use
the glossary of the project: ``J`` forecast joints (7), ``D`` robot DoF (7).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from manicast.robot.config import JointLimits
from manicast.skeleton import REQUIRED_JOINTS

#: Joints of a :class:`HumanObservation`, in order: the 7 forecast joints, then the waist reference.
OBSERVATION_JOINTS: tuple[str, ...] = REQUIRED_JOINTS


@dataclass(frozen=True)
class HumanObservation:
    """One motion-capture frame of the tracked person, in the world frame (metres, z up).

    Attributes:
        time_s: the stream's timestamp of the frame in seconds (monotonic within a stream).
        frame: the stream's frame number.
        joints: ``(J + 1, 3)`` float32 positions in metres of :data:`OBSERVATION_JOINTS` (the 7
            forecast joints, then the waist); a missing joint holds whatever the stream sent.
        missing: ``(J + 1,)`` bool, True where the joint was not observed in this frame.
        markers: ``(M, 3)`` float32 raw marker positions in metres as streamed, or None.
    """

    time_s: float
    frame: int
    joints: np.ndarray
    missing: np.ndarray
    markers: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(OBSERVATION_JOINTS)
        if np.shape(self.joints) != (n, 3):
            raise ValueError(f"HumanObservation.joints must be ({n}, 3) (got {np.shape(self.joints)})")
        if np.shape(self.missing) != (n,):
            raise ValueError(f"HumanObservation.missing must be ({n},) (got {np.shape(self.missing)})")
        if not np.isfinite(self.time_s):
            raise ValueError(f"HumanObservation.time_s must be finite (got {self.time_s!r})")


@dataclass(frozen=True)
class ArmState:
    """The arm's measured state.

    Attributes:
        time_s: when it was measured, seconds (the arm's clock).
        q: ``(D,)`` joint positions in rad.
        qd: ``(D,)`` joint velocities in rad/s.
        qdd: ``(D,)`` joint accelerations in rad/s^2 where the arm knows them (the kinematic arm),
            else None (the control loop then takes its last commanded acceleration).
    """

    time_s: float
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray | None = None


@dataclass(frozen=True)
class ArmCapabilities:
    """What an arm declares about itself: how it stops, and how a live run drives it.

    Attributes:
        stop: the limits of the arm's own stopping motion (velocity rad/s, acceleration rad/s^2,
            jerk rad/s^3 per joint; position limits rad): the safety watchdog plans and logs
            every stop with these, so the logged stop is the one the arm makes (the kinematic
            arm: the FR3 datasheet's; the Franka: its motion generator's, 0.5x velocity and
            acceleration, 0.1x jerk).
        settles: planner steps may run before the first recorded step
            (:attr:`~manicast.sim.rollout.ClosedLoopConfig.settle_s`): a simulated arm; False
            for an arm already at its start configuration for real.
        plans_from_command: a position-controlled arm: the planner plans from the previous
            command while the arm tracks it (:attr:`~manicast.runtime.live.LiveConfig.plan_from_command`).
        brakes_itself: the arm stops on its own along ``stop`` from its true state when told
            (a :class:`SelfBrakingArm`: the Franka's 1 kHz generator); the watchdog then tells it
            to brake and sends no targets until it resumes. Otherwise the watchdog sends its stop
            as targets, one command period ahead (the kinematic arm follows them exactly).
    """

    stop: JointLimits
    settles: bool = True
    plans_from_command: bool = False
    brakes_itself: bool = False


@runtime_checkable
class HumanSource(Protocol):
    """A live stream of the tracked person.

    Observations come in stream order: a frame whose stream time is not later than the last one
    delivered is dropped by the source, never handed over.
    """

    def poll(self) -> list[HumanObservation]:
        """Observations received since the last call, oldest first (empty when none)."""
        ...

    def latest(self) -> HumanObservation | None:
        """The newest observation received so far, or None before the first."""
        ...

    def close(self) -> None:
        """Stop receiving and release the sockets or files (idempotent)."""
        ...

    def wait_for_frames(self, timeout_s: float) -> bool:
        """Block until a frame waits for :meth:`poll` or about ``timeout_s`` s pass; True if one does.

        The live loop's stream thread sleeps on it (``LiveRun._stream_loop``). A source that is
        woken by its frames (the NatNet source) blocks on them; one that cannot be woken (a
        replay) sleeps a short poll interval and may return before ``timeout_s``.
        """
        ...

    @property
    def finished(self) -> bool:
        """True once the source will deliver nothing more (a replay at its end; a live stream never)."""
        ...


@runtime_checkable
class Arm(Protocol):
    """A 7-DoF arm driven by joint-position targets; it declares its :class:`ArmCapabilities`."""

    @property
    def capabilities(self) -> ArmCapabilities:
        """How the arm stops and how a live run drives it (an attribute or a property)."""
        ...

    def state(self) -> ArmState:
        """The newest measured state (``q`` in rad, ``qd`` in rad/s, both ``(D,)``)."""
        ...

    def command(self, q_target: np.ndarray, acceleration: np.ndarray | None = None) -> None:
        """Send a ``(D,)`` joint-position target in rad (finite, within the arm's limits).

        ``acceleration`` is the planner's ``(D,)`` rad/s^2 that leads there over one control period;
        an arm that integrates accelerations itself (the kinematic arm) uses it, a position-controlled
        arm (the Franka) ignores it.
        """
        ...

    def close(self) -> None:
        """Stop the arm's control and release the connection (idempotent)."""
        ...


@runtime_checkable
class SelfBrakingArm(Arm, Protocol):
    """An arm that stops itself along its declared stop profile (``capabilities.brakes_itself``)."""

    def brake(self) -> ArmState:
        """Decelerate to a stop within ``capabilities.stop``, hold there (until the next target).

        Returns the state the stop starts from (``qdd`` known), which the watchdog plans it from.
        """
        ...
