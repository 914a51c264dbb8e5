"""A scripted person: motion primitives (reach, hesitate, abort, step, look) over time-parameterised paths.

Task scripts drive an :class:`Actor` with calls such as ``actor.reach("R", pot, start=12.3)``; each call
schedules minimum-jerk sub-movements on the actor's paths (both wrists, pelvis, heading, gaze, forearm
pronation, wrist flexion, trunk lean) and returns when the movement ends, so a script reads like the
sequence of things a person does. :meth:`Actor.render` turns the paths into a :class:`PoseCommand`, adds
postural sway, small hand drift and breathing, and solves the body (:mod:`manicast.data.synth.body`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from manicast.conventions import MOCAP_RATE_HZ
from manicast.data.synth.anthropometry import Person
from manicast.data.synth.body import SIDES, ArmCommand, PoseCommand, Skeleton, place_markers, solve_skeleton
from manicast.data.synth.motion import Point, SuperposedPath, fitts_duration, reach_bump, smooth_noise

#: Size of restless hand movements (standard deviation per axis), metres.
FIDGET_M: float = 0.012
#: Mean pause between two restless hand movements, seconds. With :data:`HAND_DRIFT_M` set so that the
#: world-frame wrist speed percentiles (p25, p50), the stationary share and the still-history share of
#: generated handover windows match the real KTH handover (``docs/generator.md``): real hands are
#: never still for long.
FIDGET_GAP_S: float = 0.15
#: Fraction of the body's postural sway and small turns that the wrists follow (the trunk carries the
#: arms: in the real KTH handover wrist speeds in the world exceed those relative to the waist).
BODY_CARRY: float = 1.0
#: Slow drift of each wrist around its scripted path (standard deviation per axis), metres; set with
#: :data:`FIDGET_GAP_S` on the real KTH handover.
HAND_DRIFT_M: float = 0.008


@dataclass
class RenderedPerson:
    """One person's generated motion.

    Attributes:
        markers: ``(F, 25, 3)`` float64 marker positions before mocap noise, metres, world frame.
        skeleton: the solved joint centres and segment frames.
    """

    markers: np.ndarray
    skeleton: Skeleton


class Actor:
    """A person whose movements a task script schedules.

    Args:
        person: body and motor style.
        stance: pelvis position ``(x, y)`` on the floor plane, metres.
        yaw: heading in radians (0 faces +x).
        rest: initial wrist positions ``{"L": (3,), "R": (3,)}``, world frame, metres.
        rng: the actor's random stream (per-reach variability).
    """

    def __init__(
        self,
        person: Person,
        stance: Point,
        yaw: float,
        rest: dict[str, Point],
        rng: np.random.Generator,
    ):
        self.person = person
        self.rng = rng
        body = person.body
        self.hands = {s: SuperposedPath(rest[s]) for s in SIDES}
        # Tall people lower their hips a little at a table (knees slightly bent, feet apart).
        self.hip_drop = float(np.clip(0.45 * (body.shoulder_height - 1.42), 0.0, 0.05))
        self.pelvis = SuperposedPath([stance[0], stance[1], body.hip_height - self.hip_drop])
        self.yaw = SuperposedPath([yaw])
        mid = 0.5 * (np.asarray(rest["L"], float) + np.asarray(rest["R"], float))
        self.gaze = SuperposedPath(mid + np.array([0.05 * math.cos(yaw), 0.05 * math.sin(yaw), 0.0]))
        self.pronation = {s: SuperposedPath([0.0]) for s in SIDES}
        self.hand_pitch = {s: SuperposedPath([0.1]) for s in SIDES}
        self.swivel = {s: SuperposedPath([0.0]) for s in SIDES}
        self.lean = SuperposedPath([0.0])
        self.free_at = {s: 0.0 for s in SIDES}

    @property
    def name(self) -> str:
        """The participant's name."""
        return self.person.name

    # ----------------------------------------------------------------------------------------------
    # Primitives
    # ----------------------------------------------------------------------------------------------

    def position(self, side: str) -> np.ndarray:
        """Planned wrist position of ``side`` once every scheduled move has ended, metres."""
        return self.hands[side].planned.copy()

    def start_at(self, side: str, position: Point) -> None:
        """Put a wrist at ``position`` (metres) from the first frame on (before any move is scheduled).

        Raises:
            ValueError: if moves were scheduled for that hand already.
        """
        path = self.hands[side]
        if path.moves:
            raise ValueError(f"start_at: the {side} hand of {self.name!r} has moves scheduled already")
        path.start = np.asarray(position, dtype=np.float64).copy()
        path.planned = path.start.copy()

    def gaze_start(self, point: Point) -> None:
        """Where the head looks from the first frame on, metres."""
        self.gaze.start = np.asarray(point, dtype=np.float64).copy()
        self.gaze.planned = self.gaze.start.copy()

    def reach_duration(self, side: str, target: Point, tolerance: float, factor: float) -> float:
        """Fitts-law movement time in seconds, with this reach's own log-normal variability."""
        distance = float(np.linalg.norm(np.asarray(target, float) - self.hands[side].planned))
        jitter = math.exp(self.rng.normal(0.0, self.person.style.reach_jitter))
        return max(0.18, fitts_duration(distance, tolerance, self.person.style, factor * jitter))

    def reach(
        self,
        side: str,
        target: Point,
        start: float,
        *,
        tolerance: float = 0.03,
        factor: float = 1.0,
        lift: float = 0.0,
        duration: float | None = None,
        look: bool = True,
    ) -> float:
        """Move a wrist to ``target`` (metres) starting at ``start`` s; returns the end time in seconds.

        Args:
            side: ``"L"`` or ``"R"``.
            target: wrist target, world frame.
            start: start time, seconds.
            tolerance: Fitts target width, metres (smaller is slower).
            factor: duration multiplier (urgency < 1).
            lift: extra upward arc in metres (over objects on the table).
            duration: fixed movement time instead of Fitts' law, seconds.
            look: turn the head to the target just before the hand moves.
        """
        target = np.asarray(target, dtype=np.float64)
        path = self.hands[side]
        if duration is None:
            duration = self.reach_duration(side, target, tolerance, factor)
        bump = reach_bump(self.rng, path.planned, target, self.person.style, lift)
        skew = self.person.style.peak_skew * math.exp(self.rng.normal(0.0, 0.08))
        end = path.move_to(target, start, duration, bump=bump, skew=max(1.0, skew))
        if look:
            self.look_at(target, start - self.rng.uniform(0.05, 0.25))
        self.free_at[side] = max(self.free_at[side], end)
        return end

    def hesitant_reach(
        self, side: str, target: Point, start: float, *, fraction: float, pause: float, **kwargs: Any
    ) -> float:
        """A reach that stops part-way (``fraction`` of the path) for ``pause`` s, then goes on."""
        target = np.asarray(target, dtype=np.float64)
        here = self.hands[side].planned
        mid = here + fraction * (target - here) + np.array([0.0, 0.0, 0.02])
        first = self.reach(side, mid, start, **kwargs)
        return self.reach(
            side, target, first + pause, look=False, **{k: v for k, v in kwargs.items() if k != "look"}
        )

    def aborted_reach(
        self, side: str, target: Point, start: float, *, fraction: float, factor: float = 1.0
    ) -> float:
        """Start towards ``target``, turn back after ``fraction`` of the way; returns the time back home."""
        target = np.asarray(target, dtype=np.float64)
        home = self.hands[side].planned.copy()
        full = self.reach_duration(side, target, 0.05, factor)
        via = home + fraction * (target - home)
        self.reach(side, via, start, duration=max(0.2, full * (0.45 + 0.5 * fraction)))
        back_start = start + full * (0.35 + 0.4 * fraction)  # the return overlaps the outward move
        end = self.reach(side, home, back_start, tolerance=0.05, look=False)
        self.look_at(home, back_start)
        return end

    def look_at(self, point: Point, start: float, duration: float | None = None) -> float:
        """Turn the gaze to ``point`` (metres) at ``start`` s; returns when it arrives."""
        if duration is None:
            duration = self.rng.uniform(0.25, 0.45)
        return self.gaze.move_to(np.asarray(point, dtype=np.float64), max(0.0, start), duration)

    def step_to(self, xy: Point, start: float, duration: float | None = None) -> float:
        """Shift the pelvis on the floor plane to ``xy`` (metres): a side step or a weight shift."""
        here = self.pelvis.planned.copy()
        target = np.array([xy[0], xy[1], here[2]])
        dist = float(np.linalg.norm(target - here))
        if duration is None:
            duration = 0.45 + 1.1 * dist + self.rng.uniform(0.0, 0.25)
        bob = np.array([0.0, 0.0, -0.012 * min(dist / 0.3, 1.0)])
        return self.pelvis.move_to(target, start, duration, bump=bob)

    def turn_to(self, yaw: float, start: float, duration: float | None = None) -> float:
        """Turn the body to heading ``yaw`` radians."""
        here = float(self.yaw.planned[0])
        if duration is None:
            duration = 0.5 + 0.5 * abs(yaw - here) + self.rng.uniform(0.0, 0.3)
        return self.yaw.move_to([yaw], start, duration)

    def rotate_forearm(self, side: str, pronation: float, start: float, duration: float = 0.4) -> float:
        """Turn the forearm to ``pronation`` radians (0 palm down; about pi/2 to pour or hand over)."""
        return self.pronation[side].move_to([pronation], start, duration)

    def pitch_hand(self, side: str, pitch: float, start: float, duration: float = 0.35) -> float:
        """Tilt the hand to ``pitch`` radians below the horizontal (0 flat, about 1 pointing down)."""
        return self.hand_pitch[side].move_to([pitch], start, duration)

    def set_lean(self, lean: float, start: float, duration: float = 0.8) -> float:
        """Extra habitual trunk lean in radians (looking down at work), reached smoothly."""
        return self.lean.move_to([lean], start, duration)

    def overlay(
        self,
        side: str,
        start: float,
        end: float,
        offsets: Callable[[np.ndarray], np.ndarray],
        fade: float = 0.3,
    ) -> None:
        """Add a periodic motion (stirring, chopping, wiping) to a wrist over ``[start, end]`` s."""
        self.hands[side].add_overlay(start, end, offsets, fade)

    # ----------------------------------------------------------------------------------------------
    # Rendering
    # ----------------------------------------------------------------------------------------------

    def command(self, num_frames: int, rate_hz: float = MOCAP_RATE_HZ) -> PoseCommand:
        """The scripted paths plus sway, drift and tremor, as a :class:`PoseCommand` of ``num_frames``."""
        rng = self.rng
        style = self.person.style
        pelvis = self.pelvis.render(num_frames, rate_hz)
        sway = smooth_noise(rng, num_frames, rate_hz, 2, style.sway, 1.6)
        pelvis[:, :2] += sway
        pelvis[:, 2] += smooth_noise(rng, num_frames, rate_hz, 1, 0.003, 1.0)[:, 0]
        yaw_noise = smooth_noise(rng, num_frames, rate_hz, 1, 0.02, 1.5)[:, 0]
        yaw = self.yaw.render(num_frames, rate_hz)[:, 0] + yaw_noise
        arms = {}
        for s in SIDES:
            wrist = self.hands[s].render(num_frames, rate_hz)
            # The hands go along with the body's sway and small turns (the trunk carries the arms).
            rel = wrist[:, :2] - pelvis[:, :2]
            turn = yaw_noise[:, None] * np.stack([-rel[:, 1], rel[:, 0]], axis=-1)
            wrist[:, :2] += BODY_CARRY * (sway + turn)
            wrist += smooth_noise(rng, num_frames, rate_hz, 3, HAND_DRIFT_M, 0.45)
            wrist += self._fidget(num_frames, rate_hz)
            arms[s] = ArmCommand(
                wrist=wrist,
                swivel=self.swivel[s].render(num_frames, rate_hz)[:, 0]
                + smooth_noise(rng, num_frames, rate_hz, 1, 0.08, 1.2)[:, 0],
                pronation=self.pronation[s].render(num_frames, rate_hz)[:, 0]
                + smooth_noise(rng, num_frames, rate_hz, 1, 0.12, 1.0)[:, 0],
                hand_pitch=self.hand_pitch[s].render(num_frames, rate_hz)[:, 0]
                + smooth_noise(rng, num_frames, rate_hz, 1, 0.08, 0.8)[:, 0],
            )
        gaze = self.gaze.render(num_frames, rate_hz) + smooth_noise(rng, num_frames, rate_hz, 3, 0.04, 0.9)
        lean = (
            self.lean.render(num_frames, rate_hz)[:, 0]
            + smooth_noise(rng, num_frames, rate_hz, 1, 0.015, 1.3)[:, 0]
        )
        return PoseCommand(
            pelvis=pelvis,
            yaw=yaw,
            arms=arms,
            gaze=gaze,
            lean=lean,
            side_bend=smooth_noise(rng, num_frames, rate_hz, 1, 0.01, 1.5)[:, 0],
            twist=smooth_noise(rng, num_frames, rate_hz, 1, 0.02, 1.5)[:, 0],
            pelvis_tilt=smooth_noise(rng, num_frames, rate_hz, 2, 0.01, 1.5),
        )

    def _fidget(self, num_frames: int, rate_hz: float) -> np.ndarray:
        """Small restless hand movements (1-3 cm every second or so): real hands are never still."""
        rng = self.rng
        path = SuperposedPath(np.zeros(3))
        t, end = rng.uniform(0.0, 1.0), num_frames / rate_hz
        while t < end:
            offset = rng.normal(0.0, FIDGET_M, 3) * np.array([1.0, 1.0, 0.6])
            duration = rng.uniform(0.3, 0.8)
            path.move_to(offset, t, duration)
            t += duration + rng.exponential(FIDGET_GAP_S)
        return path.render(num_frames, rate_hz)

    def render(self, num_frames: int, rate_hz: float = MOCAP_RATE_HZ) -> RenderedPerson:
        """Solve the body for every frame and place the 25 markers (before mocap noise)."""
        cmd = self.command(num_frames, rate_hz)
        skel = solve_skeleton(self.person.body, self.person.style, cmd, rate_hz)
        t = np.arange(num_frames) / rate_hz
        breath_rate = self.rng.uniform(0.2, 0.3)
        breathing = 0.0025 * np.sin(2 * np.pi * breath_rate * t + self.rng.uniform(0, 2 * np.pi))
        return RenderedPerson(markers=place_markers(self.person.body, skel, breathing), skeleton=skel)
