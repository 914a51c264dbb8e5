"""Solo work: what a person does at their own station between interactions (most of an episode).

In CoMaD most of a stirring or handover episode is solo cooking work (chopping, fetching from a bowl,
scraping the board, pauses, glances), and the interactions are short, rare and abrupt. Both the
stirring and the handover scripts fill the time around their interactions with :class:`SoloWork`.
"""

from __future__ import annotations

import numpy as np

from manicast import world as scene
from manicast.data.synth.actor import Actor
from manicast.data.synth.motion import Point, chop_overlay, shake_overlay, wipe_overlay
from manicast.data.synth.tasks.common import dominant_hand, facing, local_point, other_hand


class SoloWork:
    """Fills time with a person's own cooking work at their station (what happens between interactions).

    Activities: chopping bouts (knife hand strokes at 2-4 Hz while the other hand holds the food),
    pauses, fetching from the bowl, scraping the board, shifting hands, glances at the partner.

    Args:
        actor: who works.
        side: ``"human"`` or ``"partner"`` (which station).
        rng: random stream.
        partner_head: where the partner's head is (for glances), metres.
    """

    def __init__(self, actor: Actor, side: str, rng: np.random.Generator, partner_head: Point):
        self.actor = actor
        self.side = side
        self.rng = rng
        self.station = scene.STATIONS[side]
        self.partner_head = np.asarray(partner_head, dtype=np.float64)
        self.knife = dominant_hand(actor)
        self.holder = other_hand(self.knife)
        hand_sign = 1.0 if self.knife == "R" else -1.0
        self.knife_home = local_point(side, self.station.board, 0.0, -hand_sign * 0.07, 0.04)
        self.holder_home = local_point(side, self.station.board, 0.01, hand_sign * 0.08, 0.0)

    def _rest(self, hand: str) -> np.ndarray:
        return np.asarray(
            self.station.rest_left if hand == "L" else self.station.rest_right, dtype=np.float64
        )

    def fill(self, t0: float, t1: float) -> float:
        """Schedule solo work over ``[t0, t1]`` seconds; returns the time it ends (``<= t1``)."""
        a, rng = self.actor, self.rng
        t = max(t0, a.free_at["L"], a.free_at["R"])
        while t < t1 - 0.4:
            left = t1 - t
            choice = rng.choice(
                ["chop", "pause", "fetch", "scrape", "shift", "glance", "wipe"],
                p=[0.34, 0.18, 0.14, 0.1, 0.1, 0.07, 0.07],
            )
            if choice == "chop" and left > 1.6:
                t = self._chop(t, min(left, rng.uniform(1.2, 5.5)))
            elif choice == "fetch" and left > 2.6:
                t = self._fetch(t)
            elif choice == "scrape" and left > 1.8:
                t = self._scrape(t)
            elif choice == "shift" and left > 1.0:
                t = self._shift(t)
            elif choice == "wipe" and left > 2.5:
                t = self._wipe(t, min(left - 0.8, rng.uniform(1.5, 4.0)))
            elif choice == "glance" and left > 1.2:
                t = self._glance(t, min(left, rng.uniform(0.8, 2.0)))
            else:
                t = t + min(left, rng.uniform(0.3, 2.0))  # a pause: hands stay where they are
        return t

    def to_work_pose(self, t: float) -> float:
        """Bring both hands to the board (knife and holding hand); returns the arrival time."""
        a, rng = self.actor, self.rng
        end = t
        for hand, home in ((self.knife, self.knife_home), (self.holder, self.holder_home)):
            jitter = rng.normal(0.0, 0.012, 3) * np.array([1, 1, 0.3])
            if np.linalg.norm(a.position(hand) - home) > 0.03:
                end = max(end, a.reach(hand, home + jitter, t + rng.uniform(0.0, 0.15), tolerance=0.03))
        return end

    def _chop(self, t: float, duration: float) -> float:
        a, rng = self.actor, self.rng
        start = self.to_work_pose(t)
        end = start + duration
        freq = rng.uniform(1.5, 3.2)
        amp = rng.uniform(0.015, 0.04)
        a.overlay(self.knife, start, end, chop_overlay(rng, amp, freq, (0.0, 0.0, 0.0)), fade=0.2)
        # The holding hand creeps back along the food, the knife follows it.
        creep = (
            local_point(self.side, np.zeros(3), -0.0, 1.0, 0.0)
            * (0.012 * duration)
            * (1 if self.holder == "L" else -1)
        )
        a.reach(
            self.holder,
            a.position(self.holder) + creep,
            start + 0.1,
            duration=max(0.3, duration - 0.2),
            look=False,
        )
        a.reach(
            self.knife,
            a.position(self.knife) + creep,
            start + 0.2,
            duration=max(0.3, duration - 0.3),
            look=False,
        )
        a.look_at(self.station.board, start - 0.2)
        return end + rng.uniform(0.0, 0.3)

    def _fetch(self, t: float) -> float:
        a, rng = self.actor, self.rng
        # The hand on the bowl's side of the body fetches (the other one only now and then).
        _, ly = facing(self.side)
        bowl_side = "L" if (self.station.bowl[1] - self.actor.pelvis.start[1]) * ly > 0 else "R"
        hand = bowl_side if rng.random() < 0.85 else other_hand(bowl_side)
        bowl = np.asarray(self.station.bowl) + rng.normal(0.0, 0.02, 3) * np.array([1, 1, 0.3])
        arrive = a.reach(hand, bowl, t, tolerance=0.04, lift=rng.uniform(0.02, 0.06))
        a.pitch_hand(hand, 0.6, arrive - 0.2)
        grasp = arrive + rng.uniform(0.25, 0.7)
        a.pitch_hand(hand, 0.1, grasp)
        drop = local_point(
            self.side, self.station.board, rng.uniform(-0.04, 0.04), rng.uniform(-0.05, 0.05), 0.05
        )
        back = a.reach(hand, drop, grasp, tolerance=0.04, lift=rng.uniform(0.02, 0.05))
        if rng.random() < 0.5:
            a.overlay(
                hand,
                back,
                back + rng.uniform(0.3, 0.7),
                shake_overlay(rng, 0.01, rng.uniform(3, 5)),
                fade=0.1,
            )
        return back + rng.uniform(0.3, 0.8)

    def _scrape(self, t: float) -> float:
        a, rng = self.actor, self.rng
        start = self.to_work_pose(t)
        edge = local_point(
            self.side, self.station.board, rng.uniform(-0.05, 0.03), rng.uniform(-0.14, -0.08), 0.02
        )
        if self.knife == "L":
            edge = local_point(
                self.side, self.station.board, rng.uniform(-0.05, 0.03), rng.uniform(0.08, 0.14), 0.02
            )
        home = a.position(self.knife)
        t_mid = a.reach(self.knife, edge, start, tolerance=0.05, look=True)
        t_back = a.reach(self.knife, home, t_mid + rng.uniform(0.05, 0.2), tolerance=0.04, look=False)
        if rng.random() < 0.5:
            t_mid = a.reach(self.knife, edge, t_back + 0.05, tolerance=0.05, look=False)
            t_back = a.reach(self.knife, home, t_mid + 0.1, tolerance=0.04, look=False)
        return t_back + rng.uniform(0.1, 0.5)

    def _wipe(self, t: float, duration: float) -> float:
        """Wipe the table beside the board with the free hand (a cloth), then put the hand back."""
        a, rng = self.actor, self.rng
        hand = self.holder
        spot = local_point(
            self.side, self.station.board, rng.uniform(-0.05, 0.1), 0.22 if hand == "L" else -0.22, -0.03
        )
        home = a.position(hand)
        start = a.reach(hand, spot, t, tolerance=0.06)
        direction = (
            local_point(self.side, np.zeros(3), 0.0, 1.0, 0.0)
            if rng.random() < 0.5
            else local_point(self.side, np.zeros(3), 1.0, 0.0, 0.0)
        )
        a.overlay(
            hand,
            start,
            start + duration,
            wipe_overlay(rng, rng.uniform(0.05, 0.12), rng.uniform(0.8, 1.6), direction),
            fade=0.3,
        )
        return a.reach(hand, home, start + duration, tolerance=0.04, look=False) + rng.uniform(0.1, 0.4)

    def _shift(self, t: float) -> float:
        a, rng = self.actor, self.rng
        hand = "L" if rng.random() < 0.5 else "R"
        if rng.random() < 0.5:
            target = self._rest(hand) + rng.normal(0, 0.02, 3) * np.array([1, 1, 0.2])
        else:
            target = a.position(hand) + rng.normal(0, 0.06, 3) * np.array([1, 1, 0.3])
            target[2] = max(target[2], scene.TABLE_TOP_Z + 0.05)
        return a.reach(hand, target, t, tolerance=0.05, look=False) + rng.uniform(0.0, 0.5)

    def _glance(self, t: float, duration: float) -> float:
        a = self.actor
        a.look_at(self.partner_head, t)
        a.look_at(self.station.board, t + duration - 0.3)
        return t + duration
