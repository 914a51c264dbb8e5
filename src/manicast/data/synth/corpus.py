"""Single-person motion for pre-training: the role AMASS plays in the paper.

Each episode is a new person (stature 1.55-1.95 m, their own motor style) doing a random sequence of
everyday activities for about a minute:

* **reaches** to targets all over the workspace (any azimuth a hand can reach, low to overhead, near to
  full arm's length), at speeds from slow and careful to fast, often as pick-and-place pairs, sometimes
  with hesitations or aborted halfway; the trunk starts leaning towards a far or low target before the
  hand leaves (:data:`TRUNK_LEAD_S`);
* **bending low** (squatting or stooping to pick up or put down something near the floor) and
  **overhead** reaching (a shelf, a bar; holding a bar, sometimes hanging or pulling up);
* **climbing** a few rungs of a ladder or climbing frame hand over hand, and back down;
* **gestures**: waving, pointing (arm extended, held, lowered), talking beats in front of the chest,
  touching the face or head, stretching both arms;
* **periodic work** at a table: stirring, chopping, wiping;
* **exercise**: both arms circling or raising and lowering, as in warm-ups and sports;
* **walking**: a steady pace (:data:`WALK_SPEED_MPS`) along a gently curving path for a few steps to a
  few metres, arms swinging or **carrying** something in both hands, sometimes over uneven ground;
  **pauses** (arms hanging or resting on the table), **turns** in place and **side steps** (the hands
  move with the body).

Every parameter's source (a measurement on the shared CMU and KTH recordings, or a published value)
is given beside it and in ``docs/corpus.md``; ``metadata["activities"]`` of an episode lists what was
scheduled when.

There are no transition windows. Episodes are written as one-person CoMaD-format files
``OUT/corpus/{train,val,test}/corpus_<i>.json`` (120 Hz, 25 markers, mocap noise and dropouts as in
the dataset), so every reader and ``manicast train base --data OUT`` take it like any corpus.
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from manicast.conventions import MOCAP_RATE_HZ
from manicast.data.comad import write_comad_episode
from manicast.data.episode import Episode, PersonTrack
from manicast.data.synth.actor import Actor
from manicast.data.synth.anthropometry import Person
from manicast.data.synth.body import SIDE_SIGN
from manicast.data.synth.mocap import WRITE_DECIMALS, MocapNoise, apply_mocap_artifacts
from manicast.data.synth.motion import Point, chop_overlay, circle_overlay, wave_overlay, wipe_overlay
from manicast.skeleton import COMAD_MARKERS

logger = logging.getLogger(__name__)

#: Task name of corpus episodes (their directory and file-name prefix).
CORPUS_TASK: str = "corpus"
#: Length of one corpus episode, seconds.
EPISODE_S: float = 60.0
#: Share of episodes in the validation and test splits.
HELD_OUT_FRACTION: float = 0.05
#: Activities and how often each is chosen (a relative weight per choice; the time share each gets
#: is measured in docs/corpus.md). Locomotion, object handling, gestures, overhead reaching and
#: climbing are all part of what a real corpus such as AMASS holds (Mahmood et al. 2019: 15 optical
#: mocap datasets, over 40 h, 300 subjects and 11,000 motions; the CMU database is one of them, its
#: categories include locomotion, playground climbing and hanging, interaction and sports).
ACTIVITIES: dict[str, float] = {
    "walk": 0.28,
    "reach": 0.15,
    "pick_place": 0.10,
    "bend_low": 0.07,
    "overhead": 0.06,
    "climb": 0.015,
    "point": 0.03,
    "wave": 0.03,
    "talk": 0.06,
    "touch_head": 0.02,
    "stretch": 0.02,
    "stir": 0.03,
    "chop": 0.02,
    "wipe": 0.03,
    "pause": 0.02,
    "exercise": 0.05,
    "turn": 0.04,
    "step": 0.03,
}
#: How long the trunk starts moving before the hand in a reach, seconds: the measured median lead of
#: BackTop before wrist onset is 0.09 s in the KTH handover and 0.375 s in CMU subject 01
#: (forecastability.lead_times; 3 and 13 movements).
TRUNK_LEAD_S: tuple[float, float] = (0.05, 0.4)
#: Largest anticipatory trunk lean before a reach to a far, low target, radians.
TRUNK_LEAD_RAD: float = 0.25
#: Cruising walking speed, m/s: from the measured pelvis speed of CMU subject 03 walking on uneven
#: terrain (p10 0.39, p50 0.65, p90 0.96 m/s) up to comfortable adult gait on level ground
#: (1.27-1.46 m/s, Bohannon 1997, Age Ageing 26:15-19).
WALK_SPEED_MPS: tuple[float, float] = (0.45, 1.4)
#: Cruising time of one walk, seconds (CMU 03's walks last 3-40 s; "a few steps" to a few metres).
WALK_CRUISE_S: tuple[float, float] = (1.5, 8.0)
#: Largest turning rate of a curving walk, degrees per second.
WALK_TURN_DEG_S: float = 35.0
#: Spacing of the superposed walking sub-movements, seconds.
WALK_KNOT_S: float = 0.4
#: Stride (arm swing) frequency at the slowest and the fastest walking speed, Hz (interpolated with the
#: speed): CMU 03's measured wrist-swing frequency is 0.56-0.83 Hz at 0.65 m/s median pace; a
#: comfortable cadence of 100-120 steps/min on level ground is 0.83-1.0 Hz.
STRIDE_HZ: tuple[float, float] = (0.6, 1.0)
#: Arm swing amplitude at the wrist in walking, metres (half peak-to-peak, forward-back): CMU 03's
#: measured body-frame forward-back wrist swing is 0.05-0.14 m (median 0.11 m) over its four trials;
#: with this range the corpus's walks without a load have CMU 03's median body-frame wrist speed
#: (0.29-0.31 m/s against 0.308 m/s measured).
ARM_SWING_M: tuple[float, float] = (0.06, 0.16)
#: Vertical pelvis oscillation of walking (amplitude, twice per stride) and side sway (once per
#: stride), metres: 2-5 cm peak to peak (Gard et al. 2004).
PELVIS_BOB_M: float = 0.018
PELVIS_SWAY_M: float = 0.02
#: Chance that a walk goes over uneven ground (kerbs, slopes, rough terrain as in CMU subject 03).
UNEVEN_CHANCE: float = 0.4
#: Standard deviation of the ground-height change per walking knot (0.4 s) on uneven ground, metres:
#: a random walk with this step gives a median 1-s vertical BackTop displacement of about 0.09 m,
#: CMU 03's measured median (0.093 m; p90 0.18 m).
UNEVEN_STEP_M: float = 0.085
#: Largest ground height above or below the start of an uneven walk, metres.
UNEVEN_MAX_M: float = 0.4
#: Chance that a walk carries something in both hands in front (no arm swing).
CARRY_CHANCE: float = 0.2
#: How far the pelvis drops to pick up something low, metres.
SQUAT_DEPTH_M: tuple[float, float] = (0.08, 0.4)
#: Duration of going down or standing up, seconds (sit-to-stand takes about 1-2 s in healthy adults).
SIT_STAND_S: tuple[float, float] = (0.8, 1.8)
#: How far the body rises when hanging from or pulling up on an overhead bar, metres.
PULL_UP_M: tuple[float, float] = (0.05, 0.3)
#: Rung spacing of a ladder or climbing frame, metres (ladders: about 0.25-0.30 m).
RUNG_SPACING_M: tuple[float, float] = (0.22, 0.32)
#: Duration of raising or lowering the body by one rung, seconds.
CLIMB_STEP_S: tuple[float, float] = (0.6, 1.1)


class _Subject:
    """An actor plus where its table and rest poses are (in its own frame)."""

    def __init__(self, person: Person, rng: np.random.Generator):
        self.rng = rng
        self.person = person
        body = person.body
        yaw = float(rng.uniform(-math.pi, math.pi))
        self.table_height = float(rng.uniform(0.78, 0.95)) if rng.random() < 0.6 else None
        rest: dict[str, Point] = {s: self._hanging(s, (0.0, 0.0), yaw) for s in ("L", "R")}
        self.actor = Actor(person, (0.0, 0.0), yaw, rest, rng)
        self.arm = body.arm_length

    # Frames: person-local offsets (forward, left, up) from the current planned pelvis and heading.
    def world(self, forward: float, left: float, up: float) -> np.ndarray:
        """World point of a person-frame offset from the (planned) pelvis, metres."""
        p = self.actor.pelvis.planned
        yaw = float(self.actor.yaw.planned[0])
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([p[0] + c * forward - s * left, p[1] + s * forward + c * left, p[2] + up])

    def _hanging(self, side: str, xy: tuple[float, float], yaw: float) -> np.ndarray:
        b = self.person.body
        c, s = math.cos(yaw), math.sin(yaw)
        fwd, left = 0.03, SIDE_SIGN[side] * (b.shoulder_half_width + 0.035)
        return np.array(
            [xy[0] + c * fwd - s * left, xy[1] + s * fwd + c * left, b.hip_height - 0.045 * b.height]
        )

    def rest(self, side: str) -> np.ndarray:
        """A rest pose: hanging by the side, or on the table when there is one."""
        b = self.person.body
        if self.table_height is not None and self.rng.random() < 0.6:
            return self.world(
                0.28 + self.rng.uniform(-0.04, 0.06),
                SIDE_SIGN[side] * self.rng.uniform(0.1, 0.22),
                self.table_height + 0.04 - b.hip_height,
            )
        return self.world(0.03, SIDE_SIGN[side] * (b.shoulder_half_width + 0.035), -0.045 * b.height)

    def shoulder_offset(self, side: str) -> np.ndarray:
        """(forward, left, up) of a shoulder relative to the pelvis, metres."""
        b = self.person.body
        return np.array([0.0, SIDE_SIGN[side] * b.shoulder_half_width, b.trunk_length - b.shoulder_drop])

    def workspace_target(self, side: str) -> np.ndarray:
        """A random reachable wrist target anywhere around the person (world frame)."""
        rng = self.rng
        az = math.radians(rng.uniform(-35.0, 100.0)) * SIDE_SIGN[side]  # outward is positive for this side
        el = math.radians(rng.uniform(-65.0, 70.0))
        dist = self.arm * rng.uniform(0.35, 1.12)
        fwd = dist * math.cos(el) * math.cos(az)
        if fwd < 0.12:  # keep targets out of the torso: not behind the body
            fwd = 0.12 + rng.uniform(0.0, 0.1)
        off = self.shoulder_offset(side) + np.array(
            [fwd, dist * math.cos(el) * math.sin(az), dist * math.sin(el)]
        )
        return self.world(*off)

    def table_target(self, side: str) -> np.ndarray:
        """A random wrist target on the table top (or at waist height in front when there is none)."""
        rng = self.rng
        height = self.table_height if self.table_height is not None else self.person.body.hip_height + 0.05
        fwd = rng.uniform(0.2, 0.65)
        left = SIDE_SIGN[side] * rng.uniform(-0.1, 0.45)
        return self.world(fwd, left, height + 0.05 - self.person.body.hip_height)


#: One-handed activities the other hand may do at the same time.
ONE_HANDED: tuple[str, ...] = ("reach", "pick_place", "point", "wave", "talk", "touch_head")
#: Chance that the free hand does a one-handed activity of its own meanwhile.
BIMANUAL_CHANCE: float = 0.85


def _activity(subject: _Subject, kind: str, t: float, side: str | None = None) -> float:
    """Schedule one activity from ``t`` seconds (hand ``side``, or a random one); returns its end time.

    The activity's script is :data:`ACTIVITY_SCRIPTS` ``[kind]`` (an unknown kind is a pause).
    """
    a, rng = subject.actor, subject.rng
    if side is None:
        side = "R" if rng.random() < (0.65 if a.person.style.handedness > 0 else 0.35) else "L"
    other = "L" if side == "R" else "R"
    speed = math.exp(rng.normal(0.0, 0.3))
    return ACTIVITY_SCRIPTS.get(kind, _do_pause)(subject, kind, side, other, t, speed)


def _do_reach(subject: _Subject, kind: str, side: str, other: str, t: float, speed: float) -> float:
    """A reach into the workspace (now and then aborted, hesitant or two-handed), maybe back to rest."""
    a, rng = subject.actor, subject.rng
    target = subject.workspace_target(side)
    if rng.random() < 0.1:
        return a.aborted_reach(side, target, t, fraction=rng.uniform(0.3, 0.6), factor=speed)
    if rng.random() < 0.1:
        end = a.hesitant_reach(
            side,
            target,
            t,
            fraction=rng.uniform(0.3, 0.7),
            pause=rng.uniform(0.15, 0.6),
            factor=speed,
            tolerance=0.04,
        )
    else:
        t = _trunk_lead(subject, side, target, t)
        end = a.reach(side, target, t, factor=speed, tolerance=rng.uniform(0.02, 0.08))
        a.set_lean(0.0, end + rng.uniform(0.0, 0.3), rng.uniform(0.5, 0.9))
        if rng.random() < 0.3:  # both hands at once
            end = max(
                end,
                a.reach(other, subject.workspace_target(other), t + rng.uniform(0.0, 0.3), factor=speed),
            )
    end += rng.uniform(0.0, 0.6)
    if rng.random() < 0.5:
        end = a.reach(side, subject.rest(side), end, factor=speed, tolerance=0.06, look=False)
    return end


def _do_pick_place(subject: _Subject, kind: str, side: str, other: str, t: float, speed: float) -> float:
    """Pick an object up (table or workspace) and put it down elsewhere."""
    a, rng = subject.actor, subject.rng
    pick = subject.table_target(side) if rng.random() < 0.6 else subject.workspace_target(side)
    place = subject.table_target(side) if rng.random() < 0.6 else subject.workspace_target(side)
    t = _trunk_lead(subject, side, pick, t)
    at = a.reach(side, pick, t, factor=speed, tolerance=0.03, lift=rng.uniform(0.0, 0.06))
    a.set_lean(0.0, at + rng.uniform(0.2, 0.8), rng.uniform(0.5, 0.9))
    a.pitch_hand(side, 0.6, at - 0.2)
    grasp = at + rng.uniform(0.15, 0.6)
    a.pitch_hand(side, 0.1, grasp)
    end = a.reach(side, place, grasp, factor=speed, tolerance=0.03, lift=rng.uniform(0.02, 0.08))
    return end + rng.uniform(0.1, 0.6)


def _do_point(subject: _Subject, kind: str, side: str, other: str, t: float, speed: float) -> float:
    """Point with a stretched arm, then back to rest."""
    a, rng = subject.actor, subject.rng
    b = a.person.body
    az = math.radians(rng.uniform(-20, 80)) * SIDE_SIGN[side]
    el = math.radians(rng.uniform(-15, 35))
    off = subject.shoulder_offset(side) + 0.97 * b.arm_length * np.array(
        [math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)]
    )
    target = subject.world(*off)
    end = a.reach(side, target, t, factor=speed * 0.9, tolerance=0.06)
    a.pitch_hand(side, -0.1, end - 0.3)
    end += rng.uniform(0.2, 1.0)
    return a.reach(side, subject.rest(side), end, factor=speed, tolerance=0.08, look=False)


def _do_wave(subject: _Subject, kind: str, side: str, other: str, t: float, speed: float) -> float:
    """Raise the hand and wave it for 1-3 s, then back to rest."""
    a, rng = subject.actor, subject.rng
    b = a.person.body
    up = subject.world(0.25, SIDE_SIGN[side] * (b.shoulder_half_width + 0.15), b.trunk_length + 0.12)
    end = a.reach(side, up, t, factor=speed, tolerance=0.08)
    length = rng.uniform(1.0, 3.0)
    lateral = subject.world(0.0, 1.0, 0.0) - subject.world(0.0, 0.0, 0.0)
    a.rotate_forearm(side, 1.4, end - 0.3)
    a.overlay(
        side,
        end,
        end + length,
        wave_overlay(rng, rng.uniform(0.06, 0.12), rng.uniform(1.5, 3.0), lateral),
        fade=0.2,
    )
    a.rotate_forearm(side, 0.0, end + length)
    return a.reach(side, subject.rest(side), end + length, factor=speed, tolerance=0.08, look=False)


def _do_talk(subject: _Subject, kind: str, side: str, other: str, t: float, speed: float) -> float:
    """Gestures while talking: a few small movements of one or both hands in front of the body."""
    a, rng = subject.actor, subject.rng
    b = a.person.body
    end = t
    for _ in range(int(rng.integers(2, 6))):
        for hand in (side, other) if rng.random() < 0.4 else (side,):
            target = subject.world(
                rng.uniform(0.25, 0.4),
                SIDE_SIGN[hand] * rng.uniform(0.05, 0.3),
                b.trunk_length * rng.uniform(0.3, 0.75),
            )
            end = max(end, a.reach(hand, target, t, factor=speed * 0.8, tolerance=0.1, look=False))
        t = end + rng.uniform(0.05, 0.4)
    return end + rng.uniform(0.2, 0.8)


def _do_touch_head(subject: _Subject, kind: str, side: str, other: str, t: float, speed: float) -> float:
    """Touch the head, then back to rest."""
    a, rng = subject.actor, subject.rng
    b = a.person.body
    target = subject.world(0.1, SIDE_SIGN[side] * 0.08, b.trunk_length + 0.5 * b.neck)
    end = a.reach(side, target, t, factor=speed, tolerance=0.04, look=False) + rng.uniform(0.2, 1.0)
    return a.reach(side, subject.rest(side), end, factor=speed, tolerance=0.08, look=False)


def _do_stretch(subject: _Subject, kind: str, side: str, other: str, t: float, speed: float) -> float:
    """Both arms up and out, then back to rest."""
    a, rng = subject.actor, subject.rng
    b = a.person.body
    end = t
    for hand in ("L", "R"):
        target = subject.world(
            rng.uniform(0.0, 0.2), SIDE_SIGN[hand] * rng.uniform(0.15, 0.5), b.trunk_length + 0.45
        )
        end = max(end, a.reach(hand, target, t, factor=1.2 * speed, tolerance=0.1, look=False))
    end += rng.uniform(0.3, 1.0)
    return max(a.reach(h, subject.rest(h), end, factor=speed, tolerance=0.08, look=False) for h in ("L", "R"))


def _do_table_work(subject: _Subject, kind: str, side: str, other: str, t: float, speed: float) -> float:
    """Periodic work at the table: stirring circles, chopping (the other hand holds) or wiping."""
    a, rng = subject.actor, subject.rng
    base = subject.table_target(side)
    if kind == "stir":
        base = base + np.array([0.0, 0.0, rng.uniform(0.12, 0.25)])
    start = a.reach(side, base, t, factor=speed, tolerance=0.04)
    length = rng.uniform(2.0, 8.0)
    if kind == "stir":
        fn = circle_overlay(
            rng, rng.uniform(0.03, 0.08), rng.uniform(0.5, 1.4), direction=1 if rng.random() < 0.6 else -1
        )
    elif kind == "chop":
        fn = chop_overlay(rng, rng.uniform(0.02, 0.06), rng.uniform(1.8, 4.5), (0.0, 0.0, 0.0))
        a.reach(
            other,
            base + (subject.world(0.0, SIDE_SIGN[other] * 0.1, 0.0) - subject.world(0, 0, 0)),
            t,
            factor=speed,
            tolerance=0.05,
            look=False,
        )
    else:
        direction = subject.world(0.0, 1.0, 0.0) - subject.world(0.0, 0.0, 0.0)
        if rng.random() < 0.5:
            direction = subject.world(1.0, 0.0, 0.0) - subject.world(0.0, 0.0, 0.0)
        fn = wipe_overlay(rng, rng.uniform(0.05, 0.15), rng.uniform(0.8, 1.8), direction[:2].tolist() + [0.0])
    a.overlay(side, start, start + length, fn, fade=0.3)
    return start + length + rng.uniform(0.1, 0.6)


def _do_turn(subject: _Subject, kind: str, side: str, other: str, t: float, speed: float) -> float:
    """Turn on the spot by 20-120 degrees, the hands carried along."""
    a, rng = subject.actor, subject.rng
    yaw = float(a.yaw.planned[0]) + rng.choice([-1, 1]) * math.radians(rng.uniform(20, 120))
    return _turn_with_hands(subject, yaw, t) + rng.uniform(0.0, 0.5)


def _do_step(subject: _Subject, kind: str, side: str, other: str, t: float, speed: float) -> float:
    """A step to a nearby spot, the hands carried along."""
    rng = subject.rng
    target = subject.world(rng.uniform(-0.25, 0.3), rng.uniform(-0.4, 0.4), 0.0)
    return _step_with_hands(subject, target[:2], t) + rng.uniform(0.0, 0.4)


def _do_walk(subject: _Subject, kind: str, side: str, other: str, t: float, speed: float) -> float:
    """A walk (see :func:`_walk`)."""
    return _walk(subject, t)


def _do_bend_low(subject: _Subject, kind: str, side: str, other: str, t: float, speed: float) -> float:
    """Bend down low (see :func:`_bend_low`)."""
    return _bend_low(subject, t)


def _do_overhead(subject: _Subject, kind: str, side: str, other: str, t: float, speed: float) -> float:
    """Reach overhead (see :func:`_overhead`)."""
    return _overhead(subject, t)


def _do_climb(subject: _Subject, kind: str, side: str, other: str, t: float, speed: float) -> float:
    """Climb a step (see :func:`_climb`)."""
    return _climb(subject, t)


def _do_exercise(subject: _Subject, kind: str, side: str, other: str, t: float, speed: float) -> float:
    """Arm exercises (see :func:`_exercise`)."""
    return _exercise(subject, t)


def _do_pause(subject: _Subject, kind: str, side: str, other: str, t: float, speed: float) -> float:
    """Stand still for 0.3-2 s, now and then letting both hands rest."""
    a, rng = subject.actor, subject.rng
    end = t + rng.uniform(0.3, 2.0)
    if rng.random() < 0.3:
        for hand in ("L", "R"):
            a.reach(hand, subject.rest(hand), t, tolerance=0.08, look=False)
    return end


#: An activity script: ``(subject, kind, side, other, t, speed) -> end time (s)``; ``side`` is the
#: acting hand, ``other`` the free one, ``speed`` the movement-time factor of this activity.
ActivityScript = Callable[[_Subject, str, str, str, float, float], float]
#: Activity kind (:data:`ACTIVITIES`) -> its script.
ACTIVITY_SCRIPTS: dict[str, ActivityScript] = {
    "reach": _do_reach,
    "pick_place": _do_pick_place,
    "point": _do_point,
    "wave": _do_wave,
    "talk": _do_talk,
    "touch_head": _do_touch_head,
    "stretch": _do_stretch,
    "stir": _do_table_work,
    "chop": _do_table_work,
    "wipe": _do_table_work,
    "turn": _do_turn,
    "step": _do_step,
    "walk": _do_walk,
    "bend_low": _do_bend_low,
    "overhead": _do_overhead,
    "climb": _do_climb,
    "exercise": _do_exercise,
}


def _trunk_lead(subject: _Subject, side: str, target: np.ndarray, t: float) -> float:
    """Lean the trunk towards a reach target before the hand leaves; returns when the hand starts.

    The lean grows with how far forward and down the target lies (up to :data:`TRUNK_LEAD_RAD`); the
    hand starts :data:`TRUNK_LEAD_S` seconds after the trunk.
    """
    a, rng = subject.actor, subject.rng
    p, yaw = a.pelvis.planned, float(a.yaw.planned[0])
    d = np.asarray(target, float) - (p + np.array([0.0, 0.0, a.person.body.trunk_length]))
    forward = math.cos(yaw) * d[0] + math.sin(yaw) * d[1]
    reach = max(0.0, forward - 0.5 * d[2]) / a.person.body.arm_length
    lean = TRUNK_LEAD_RAD * min(1.0, reach) * rng.uniform(0.5, 1.0)
    lead = float(rng.uniform(*TRUNK_LEAD_S))
    if lean > 0.01:
        a.set_lean(lean, t, lead + rng.uniform(0.3, 0.6))
        return t + lead
    return t


def _body_offsets(subject: _Subject) -> dict[str, np.ndarray]:
    """Each wrist's planned position in the person's frame (forward, left, up from the pelvis)."""
    a = subject.actor
    p, yaw = a.pelvis.planned, float(a.yaw.planned[0])
    c, s = math.cos(yaw), math.sin(yaw)
    out = {}
    for hand in ("L", "R"):
        d = a.position(hand) - p
        out[hand] = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])
    return out


def _carry_hands(subject: _Subject, offsets: dict[str, np.ndarray], start: float, end: float) -> None:
    """Move the wrists with the body: back to their body-frame ``offsets`` once it has moved."""
    for hand, off in offsets.items():
        subject.actor.reach(hand, subject.world(*off), start, duration=max(0.2, end - start), look=False)


def _turn_with_hands(subject: _Subject, yaw: float, t: float) -> float:
    """Turn in place; the hands turn with the body."""
    offsets = _body_offsets(subject)
    end = subject.actor.turn_to(yaw, t)
    _carry_hands(subject, offsets, t, end)
    return end


def _step_with_hands(subject: _Subject, xy: np.ndarray, t: float) -> float:
    """Step to ``xy`` (metres); the hands come along."""
    offsets = _body_offsets(subject)
    end = subject.actor.step_to(xy, t)
    _carry_hands(subject, offsets, t, end)
    return end


def _exercise(subject: _Subject, t: float) -> float:
    """Both arms circle (in the sagittal plane) or raise and lower together for a few seconds."""
    a, rng = subject.actor, subject.rng
    b = a.person.body
    circles = rng.random() < 0.5
    length = rng.uniform(2.0, 6.0)
    freq = rng.uniform(0.5, 1.0)
    radius = rng.uniform(0.12, 0.28)
    start = t
    yaw = float(a.yaw.planned[0])
    forward = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    for hand in ("L", "R"):
        centre = subject.world(0.3, SIDE_SIGN[hand] * (b.shoulder_half_width + 0.05), b.trunk_length - 0.15)
        start = max(start, a.reach(hand, centre, t, tolerance=0.08, look=False))
    for hand in ("L", "R"):
        phase = 0.0 if (circles or rng.random() < 0.7) else math.pi
        a.overlay(
            hand, start, start + length, _arm_cycle(forward, up, radius, freq, phase, circles), fade=0.4
        )
    end = start + length
    return max(a.reach(h, subject.rest(h), end, tolerance=0.08, look=False) for h in ("L", "R"))


def _arm_cycle(
    forward: np.ndarray, up: np.ndarray, radius: float, freq_hz: float, phase: float, circles: bool
) -> Callable[[np.ndarray], np.ndarray]:
    """Arm circles in the forward-up plane, or straight raises along ``up``."""

    def offsets(t: np.ndarray) -> np.ndarray:
        w = 2 * np.pi * freq_hz * t + phase
        if circles:
            return radius * (np.cos(w)[:, None] * forward + np.sin(w)[:, None] * up)
        return 1.5 * radius * np.sin(w)[:, None] * up + 0.3 * radius * np.cos(w)[:, None] * forward

    return offsets


def _walk(subject: _Subject, t: float) -> float:
    """Walk at a steady pace along a gently curving path, arms swinging or carrying something in front.

    The pelvis, heading and hands follow chains of superposed minimum-jerk sub-movements, one every
    :data:`WALK_KNOT_S` seconds and each lasting three knots, so the pace builds up, cruises at the
    sampled speed (with a small in-stride ripple) and dies down, instead of one start-stop movement.
    """
    a, rng = subject.actor, subject.rng
    b = a.person.body
    yaw = float(a.yaw.planned[0]) + math.radians(rng.uniform(-70.0, 70.0))
    t = _turn_with_hands(subject, yaw, t) - 0.3
    speed = float(rng.uniform(*WALK_SPEED_MPS))
    cruise = float(rng.uniform(*WALK_CRUISE_S))
    turn_rate = math.radians(rng.uniform(-WALK_TURN_DEG_S, WALK_TURN_DEG_S))
    carry = rng.random() < CARRY_CHANCE
    knots = max(2, int(round(cruise / WALK_KNOT_S)))
    span = 3.0 * WALK_KNOT_S
    hand_offsets = {}
    for hand in ("L", "R"):
        if carry:  # both hands hold a box or tray in front of the belly
            hand_offsets[hand] = np.array(
                [0.32, SIDE_SIGN[hand] * rng.uniform(0.1, 0.2), b.trunk_length * rng.uniform(0.3, 0.5)]
            )
        else:
            hand_offsets[hand] = np.array(
                [0.03, SIDE_SIGN[hand] * (b.shoulder_half_width + 0.035), -0.045 * b.height + a.hip_drop]
            )
    if carry:  # pick it up first
        t = max(
            a.reach(h, subject.world(*hand_offsets[h]), t, tolerance=0.05, look=False) for h in ("L", "R")
        )
        t -= 0.2
    pelvis = a.pelvis.planned.copy()
    level, ground = float(pelvis[2]), np.zeros(knots)
    if rng.random() < UNEVEN_CHANCE:  # the ground rises and falls, back to the start level at the end
        ground = np.clip(np.cumsum(rng.normal(0.0, UNEVEN_STEP_M, knots)), -UNEVEN_MAX_M, UNEVEN_MAX_M)
        ground[-1] = 0.0
    heading = yaw
    for k in range(knots):
        heading += turn_rate * WALK_KNOT_S
        pelvis = pelvis + speed * WALK_KNOT_S * np.array([math.cos(heading), math.sin(heading), 0.0])
        pelvis[2] = level + ground[k]
        s = t + k * WALK_KNOT_S
        a.pelvis.move_to(pelvis, s, span)
        a.yaw.move_to([heading], s, span)
        c, sn = math.cos(heading), math.sin(heading)
        for hand, off in hand_offsets.items():
            world = pelvis + np.array([c * off[0] - sn * off[1], sn * off[0] + c * off[1], off[2]])
            a.hands[hand].move_to(world, s, span)
    end = t + (knots - 1) * WALK_KNOT_S + span
    for hand in ("L", "R"):
        a.free_at[hand] = max(a.free_at[hand], end)
    pace = (speed - WALK_SPEED_MPS[0]) / (WALK_SPEED_MPS[1] - WALK_SPEED_MPS[0])
    stride_hz = (STRIDE_HZ[0] + pace * (STRIDE_HZ[1] - STRIDE_HZ[0])) * math.exp(rng.normal(0.0, 0.08))
    heading_at = _heading_profile(yaw, turn_rate, knots * WALK_KNOT_S, 0.5 * span)
    if not carry:
        swing = rng.uniform(*ARM_SWING_M)
        for hand in ("L", "R"):
            phase = 0.0 if hand == "L" else math.pi
            a.overlay(hand, t + 0.3, end - 0.3, _swing(heading_at, swing, stride_hz, phase), fade=0.5)
    a.pelvis.add_overlay(t, end, _bob(heading_at, stride_hz), fade=0.4)
    a.look_at(pelvis + 3.0 * np.array([math.cos(heading), math.sin(heading), 0.0]) + np.array([0, 0, 0.5]), t)
    if carry:  # put it down at the end (on a table or low)
        end = max(
            a.reach(h, subject.table_target(h) if rng.random() < 0.5 else subject.rest(h), end, look=False)
            for h in ("L", "R")
        )
    return end


def _heading_profile(
    yaw0: float, turn_rate: float, turn_s: float, delay_s: float
) -> Callable[[np.ndarray], np.ndarray]:
    """Heading (radians) at ``t`` seconds into a walk that turns at ``turn_rate`` rad/s for ``turn_s``."""

    def heading(t: np.ndarray) -> np.ndarray:
        return yaw0 + turn_rate * np.clip(t - delay_s, 0.0, turn_s)

    return heading


def _bend_low(subject: _Subject, t: float) -> float:
    """Squat or bend down to pick up (or put down) something low, then stand up again."""
    a, rng = subject.actor, subject.rng
    side = "R" if rng.random() < 0.6 else "L"
    hands = ("L", "R") if rng.random() < 0.3 else (side,)
    pelvis = a.pelvis.planned.copy()
    depth = float(rng.uniform(*SQUAT_DEPTH_M))
    down = float(rng.uniform(*SIT_STAND_S))
    targets = {
        h: subject.world(
            rng.uniform(0.25, 0.55),
            SIDE_SIGN[h] * rng.uniform(0.05, 0.3),
            rng.uniform(0.05, 0.5) - pelvis[2],  # height above the floor
        )
        for h in hands
    }
    a.pelvis.move_to(pelvis - np.array([0.0, 0.0, depth]), t, down)
    a.set_lean(rng.uniform(0.2, 0.6), t, down)
    end = max(a.reach(h, targets[h], t + 0.1, duration=down + rng.uniform(0.0, 0.3)) for h in hands)
    up = end + rng.uniform(0.2, 1.2)
    rise = float(rng.uniform(*SIT_STAND_S))
    a.pelvis.move_to(pelvis, up, rise)
    a.set_lean(0.0, up, rise)
    place = rng.random() < 0.5
    return max(
        a.reach(h, subject.table_target(h) if place else subject.rest(h), up + 0.1, tolerance=0.05)
        for h in hands
    )


def _overhead(subject: _Subject, t: float) -> float:
    """Reach above the head (a shelf, a bar): one or both hands; holding a bar, sometimes pull up."""
    a, rng = subject.actor, subject.rng
    b = a.person.body
    side = "R" if rng.random() < 0.6 else "L"
    both = rng.random() < 0.5
    hands = ("L", "R") if both else (side,)
    height = b.trunk_length - b.shoulder_drop + b.arm_length * rng.uniform(0.45, 0.95)
    fwd = rng.uniform(0.0, 0.35)
    end = t
    for h in hands:
        target = subject.world(fwd, SIDE_SIGN[h] * rng.uniform(0.1, 0.35), height)
        end = max(end, a.reach(h, target, t + rng.uniform(0.0, 0.15), tolerance=0.05))
    end += rng.uniform(0.3, 1.5)
    if both and rng.random() < 0.4:  # hang or pull up on the bar: the body rises, the hands stay
        pelvis = a.pelvis.planned.copy()
        lift = float(rng.uniform(*PULL_UP_M))
        end = a.pelvis.move_to(pelvis + np.array([0.0, 0.0, lift]), end, rng.uniform(0.8, 1.6))
        end = a.pelvis.move_to(pelvis, end + rng.uniform(0.2, 1.0), rng.uniform(0.8, 1.6))
    return max(a.reach(h, subject.rest(h), end, tolerance=0.08, look=False) for h in hands)


def _climb(subject: _Subject, t: float) -> float:
    """Climb a few rungs of a ladder or climbing frame hand over hand, then climb back down."""
    a, rng = subject.actor, subject.rng
    b = a.person.body
    rungs = int(rng.integers(2, 6))
    spacing = float(rng.uniform(*RUNG_SPACING_M))
    fwd = rng.uniform(0.2, 0.35)
    pelvis = a.pelvis.planned.copy()
    grip = {h: b.trunk_length + 0.25 + (spacing if h == "R" else 0.0) for h in ("L", "R")}
    end = max(
        a.reach(h, subject.world(fwd, SIDE_SIGN[h] * 0.2, grip[h]), t, tolerance=0.05) for h in ("L", "R")
    )
    rise = 0.0
    for direction in (1.0, -1.0):
        for k in range(rungs):
            hand = ("L", "R")[k % 2] if direction > 0 else ("R", "L")[k % 2]
            grip[hand] += direction * 2.0 * spacing
            if direction < 0:  # going down: the body first, then the hand
                rise -= spacing
                end = a.pelvis.move_to(pelvis + np.array([0, 0, rise]), end, rng.uniform(*CLIMB_STEP_S))
            target = pelvis + (subject.world(fwd, SIDE_SIGN[hand] * 0.2, 0.0) - a.pelvis.planned)
            target[2] = pelvis[2] + grip[hand]
            end = a.reach(hand, target, end, tolerance=0.05, factor=rng.uniform(0.8, 1.3))
            if direction > 0:
                rise += spacing
                end = a.pelvis.move_to(pelvis + np.array([0, 0, rise]), end, rng.uniform(*CLIMB_STEP_S))
            end += rng.uniform(0.0, 0.3)
    return max(a.reach(h, subject.rest(h), end, tolerance=0.08, look=False) for h in ("L", "R"))


def _swing(
    heading_at: Callable[[np.ndarray], np.ndarray], amplitude: float, freq_hz: float, phase: float
) -> Callable[[np.ndarray], np.ndarray]:
    """Arm swing of walking: forward and back along the walking direction at the stride rate."""

    def offsets(t: np.ndarray) -> np.ndarray:
        w = 2 * np.pi * freq_hz * t + phase
        h = heading_at(t)
        forward = np.stack([np.cos(h), np.sin(h), np.zeros_like(h)], axis=-1)
        up = np.array([0, 0, 1.0])
        return amplitude * np.sin(w)[:, None] * forward + 0.2 * amplitude * np.abs(np.cos(w))[:, None] * up

    return offsets


def _bob(
    heading_at: Callable[[np.ndarray], np.ndarray], freq_hz: float
) -> Callable[[np.ndarray], np.ndarray]:
    """Pelvis motion of walking: up and down twice per stride, side to side once."""

    def offsets(t: np.ndarray) -> np.ndarray:
        w = 2 * np.pi * freq_hz * t
        h = heading_at(t)
        side = np.stack([-np.sin(h), np.cos(h), np.zeros_like(h)], axis=-1)
        return (
            PELVIS_BOB_M * np.sin(2 * w)[:, None] * np.array([0, 0, 1.0])
            + PELVIS_SWAY_M * np.sin(w)[:, None] * side
        )

    return offsets


def corpus_episode(
    index: int, seed: int, duration_s: float = EPISODE_S, noise: MocapNoise | None = None
) -> Episode:
    """One corpus episode: a new person, ``duration_s`` seconds of random activities (120 Hz, 25 markers).

    The episode's random stream is ``(seed, index)``. ``metadata["activities"]`` lists the scheduled
    activities as ``(kind, start_s, end_s)`` (seconds; a one-handed activity of the free hand that
    runs alongside is not listed).
    """
    rng = np.random.default_rng([seed, 104729, index])
    person = Person.sample(f"S{index:04d}", rng)
    subject = _Subject(person, rng)
    kinds = list(ACTIVITIES)
    weights = np.array([ACTIVITIES[k] for k in kinds])
    if subject.table_height is None:  # no table: no table work
        for k in ("stir", "chop", "wipe"):
            weights[kinds.index(k)] *= 0.2
    weights = weights / weights.sum()
    t = rng.uniform(0.0, 0.5)
    hand_kinds = [k for k in kinds if k in ONE_HANDED]
    hand_weights = np.array([ACTIVITIES[k] for k in hand_kinds])
    hand_weights = hand_weights / hand_weights.sum()
    log: list[tuple[str, float, float]] = []
    while t < duration_s - 0.5:
        kind = str(rng.choice(kinds, p=weights))
        free_before = dict(subject.actor.free_at)
        end = _activity(subject, kind, t)
        log.append((kind, round(t, 3), round(min(end, duration_s), 3)))
        if kind in ONE_HANDED and rng.random() < BIMANUAL_CHANCE:
            busy = [s for s in ("L", "R") if subject.actor.free_at[s] > free_before[s]]
            if len(busy) == 1:
                other = "L" if busy[0] == "R" else "R"
                second = str(rng.choice(hand_kinds, p=hand_weights))
                end = max(end, _activity(subject, second, t + rng.uniform(0.0, 0.6), side=other))
        t = max(t, end - rng.uniform(0.0, 0.25))
    num_frames = int(round(duration_s * MOCAP_RATE_HZ))
    rendered = subject.actor.render(num_frames, MOCAP_RATE_HZ)
    positions, missing = apply_mocap_artifacts(rendered.markers, rng, MOCAP_RATE_HZ, noise or MocapNoise())
    return Episode(
        persons={person.name: PersonTrack(positions=positions, missing=missing)},
        joint_names=COMAD_MARKERS,
        rate_hz=MOCAP_RATE_HZ,
        task=CORPUS_TASK,
        name=f"{CORPUS_TASK}_{index}",
        metadata={"height_m": round(person.body.height, 4), "activities": log},
    )


def corpus_splits(count: int) -> list[str]:
    """Split of each of ``count`` episodes: the last ~5 % val, the ~5 % before them test, the rest train."""
    held = max(1, int(round(HELD_OUT_FRACTION * count))) if count >= 3 else 0
    splits = ["train"] * count
    for i in range(held):
        splits[count - 1 - i] = "val"
        splits[count - 1 - held - i] = "test"
    return splits


def write_corpus(out: str | Path, hours: float, seed: int = 0, progress: bool = False) -> dict[str, Any]:
    """Generate and write ``hours`` of corpus motion under ``OUT/corpus/{train,val,test}/``.

    Args:
        out: output directory.
        hours: total duration in hours (> 0); episodes are :data:`EPISODE_S` long, the last one shorter.
        seed: corpus seed.
        progress: show a progress bar.

    Returns:
        Summary (episodes, hours, splits, timings in seconds), also written to ``OUT/synth/summary.json``.

    Raises:
        ValueError: for a non-positive or non-finite ``hours``.
    """
    if not (math.isfinite(hours) and hours > 0):
        raise ValueError(f"hours must be a positive number (got {hours!r})")
    out = Path(out)
    total_s = hours * 3600.0
    count = max(1, math.ceil(total_s / EPISODE_S - 1e-9))
    lengths = [min(EPISODE_S, total_s - i * EPISODE_S) for i in range(count)]
    lengths = [max(2.0, x) for x in lengths]
    splits = corpus_splits(count)
    t0 = time.perf_counter()
    t_gen = t_write = 0.0
    written = []
    for i in tqdm(range(count), desc="generating corpus", unit="episode", disable=not progress):
        g0 = time.perf_counter()
        ep = corpus_episode(i, seed, lengths[i])
        ep.metadata["split"] = splits[i]
        g1 = time.perf_counter()
        written.extend(_write_one(ep, out))
        t_gen += g1 - g0
        t_write += time.perf_counter() - g1
    # The splits file of the whole corpus (the per-episode writes each saw one episode).
    lines = "".join(
        f"{CORPUS_TASK}/{s}/{CORPUS_TASK}_{i}.json\n"
        for i, s in sorted(enumerate(splits), key=lambda x: (x[1], x[0]))
    )
    (out / "splits.txt").write_text(lines, encoding="utf-8")
    summary = {
        "generator": "manicast.data.synth.corpus",
        "seed": seed,
        "hours": hours,
        "episodes": count,
        "episode_s": EPISODE_S,
        "splits": {s: splits.count(s) for s in ("train", "val", "test")},
        "generate_s": round(t_gen, 3),
        "write_s": round(t_write, 3),
        "total_s": round(time.perf_counter() - t0, 3),
    }
    (out / "synth").mkdir(parents=True, exist_ok=True)
    (out / "synth" / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    logger.info("wrote %d corpus episodes (%.2f h) to %s in %.1f s", count, hours, out, summary["total_s"])
    return summary


def _write_one(episode: Episode, out: Path) -> list[Path]:
    """Write one corpus episode (no transitions file: the corpus has no annotations)."""
    split = episode.metadata["split"]
    path = out / CORPUS_TASK / split / f"{episode.name}.json"
    return [write_comad_episode(episode, path, decimals=WRITE_DECIMALS)]
