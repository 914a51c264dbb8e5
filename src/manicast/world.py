"""The world frame and the scene geometry of the generated CoMaD episodes (one definition, imported by all).

The generator (:mod:`manicast.data.synth`) places its people and objects here, and the planning tasks
(:mod:`manicast.tasks`) put the robot and the task geometry in the same frame, so neither imports the
other.

World frame (CoMaD's, as the authors' robot stack consumed it): metres, right-handed, **z up, floor at
z = 0**. Two people stand on either side of one table and face each other along **x**:

* the **human side** (x < 0): the person who reaches into the pot (stirring), gives the object
  (handover) or sets the table with the partner. Their pelvis is at :data:`HUMAN_STANCE`, facing +x
  (yaw 0), so their left is +y.
* the **partner side** (x > table): the person whose role the robot takes later: the stirrer in reactive
  stirring, the receiver in handovers, one of the two table setters. Their pelvis is at
  :data:`PARTNER_STANCE`, facing -x (yaw pi), so their right is +y. The closed-loop experiments put a
  Franka base at :data:`ROBOT_BASE`, on the table edge in front of that person's torso.

Geometry (metres)::

        y ^                                          x: human side  ->  partner/robot side
          |        table top z = 0.90, x in [0, 0.95], y in [-0.8, 0.8]
     human pelvis (-0.13, 0)  |  board  .  pot (0.60, 0)  .  robot base (0.95, 0)  |  partner pelvis (1.10, 0)
          +--------------------------------------------------------------> x

* **Pot** at :data:`POT_CENTER` (its base on the table), radius :data:`POT_RADIUS`: its near rim lies at
  x = 0.48 m, so a wrist over the pot has x >= :data:`NEAR_POT_X` = 0.4 m, the paper's threshold for
  "near the pot" (Fig. 4).
* **Stirring**: the stirrer's dominant wrist circles :data:`STIR_CENTER` (about 0.45 m in front of
  their shoulder, 0.3 m above the pot base); when the other person reaches in, the stirrer pulls back towards
  :data:`STIR_REST` (the robot's ``s_rest`` of eq. 8 plays the same role).
* **Handover zone**: handover locations are drawn from the box :data:`HANDOVER_ZONE`, which lies 0.35-0.7 m
  (horizontally) from the partner's shoulder and from the robot base.
* **Stations**: each side has a chopping board and an ingredient bowl (:data:`STATIONS`) for the solo
  cooking work people do between interactions.

Everything here is plain data: tuples of floats in the world frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

#: Height of the floor, metres.
FLOOR_Z: Final[float] = 0.0
#: Height of the table top, metres (a Franka mounted on it sits at this height).
TABLE_TOP_Z: Final[float] = 0.90
#: Table extent along x (human edge, partner edge), metres.
TABLE_X: Final[tuple[float, float]] = (0.0, 0.95)
#: Table extent along y, metres.
TABLE_Y: Final[tuple[float, float]] = (-0.8, 0.8)

#: Pelvis (hip-joint centre) position on the floor plane (x, y) of the human-side person, metres.
HUMAN_STANCE: Final[tuple[float, float]] = (-0.13, 0.0)
#: Heading (yaw about z, radians) of the human-side person: facing +x.
HUMAN_YAW: Final[float] = 0.0
#: Pelvis position (x, y) of the partner-side person (the robot's place later), metres.
PARTNER_STANCE: Final[tuple[float, float]] = (1.10, 0.0)
#: Heading of the partner-side person: facing -x.
PARTNER_YAW: Final[float] = math.pi
#: Where the closed loop puts the robot base: on the table edge in front of the partner's torso.
ROBOT_BASE: Final[tuple[float, float, float]] = (0.95, 0.0, TABLE_TOP_Z)
#: Yaw of the robot base about z, radians: it stands on the partner's side, facing -x.
ROBOT_BASE_YAW: Final[float] = PARTNER_YAW

#: Centre of the pot's base on the table, metres.
POT_CENTER: Final[tuple[float, float, float]] = (0.60, 0.0, TABLE_TOP_Z)
#: Pot radius and height, metres.
POT_RADIUS: Final[float] = 0.12
POT_HEIGHT: Final[float] = 0.14
#: A wrist at x >= this is "near the pot" (the paper's threshold, CoMaD frame), metres.
NEAR_POT_X: Final[float] = 0.4
#: Centre of the stirrer's wrist circle (hand on the ladle above the pot), metres.
STIR_CENTER: Final[tuple[float, float, float]] = (0.63, 0.03, 1.20)
#: Radius range of the stirrer's wrist circle, metres.
STIR_RADIUS_RANGE: Final[tuple[float, float]] = (0.035, 0.06)
#: Where the stirrer pulls the hand back to while the other person is in the pot, metres.
STIR_REST: Final[tuple[float, float, float]] = (0.86, 0.24, 1.20)

#: Where the reaching person's wrist goes when adding vegetables: box (low corner, high corner), metres.
POT_DROP_ZONE: Final[tuple[tuple[float, float, float], tuple[float, float, float]]] = (
    (0.43, -0.08, 1.09),
    (0.53, 0.08, 1.21),
)
#: Handover locations are drawn from this box (low corner, high corner), metres.
HANDOVER_ZONE: Final[tuple[tuple[float, float, float], tuple[float, float, float]]] = (
    (0.38, -0.30, 1.05),
    (0.56, 0.30, 1.32),
)
#: Where the giver picks objects up (box on their side of the table), metres.
HANDOVER_PICK_ZONE: Final[tuple[tuple[float, float, float], tuple[float, float, float]]] = (
    (0.08, -0.50, 0.95),
    (0.30, 0.50, 0.98),
)
#: Where the receiver puts received objects down (box on their side), metres.
HANDOVER_PLACE_ZONE: Final[tuple[tuple[float, float, float], tuple[float, float, float]]] = (
    (0.70, -0.45, 0.95),
    (0.84, 0.45, 0.98),
)


@dataclass(frozen=True)
class Station:
    """One person's solo work place on their side of the table (world frame, metres).

    Attributes:
        board: centre of the chopping board, at wrist height over it.
        bowl: centre of the ingredient bowl, at wrist height when grasping in it.
        rest_left: where the left wrist rests between actions.
        rest_right: where the right wrist rests between actions.
    """

    board: tuple[float, float, float]
    bowl: tuple[float, float, float]
    rest_left: tuple[float, float, float]
    rest_right: tuple[float, float, float]


#: Solo work places: ``"human"`` (x < 0 side) and ``"partner"`` (x > table side).
STATIONS: Final[dict[str, Station]] = {
    "human": Station(
        board=(0.13, -0.14, 0.98),
        bowl=(0.16, -0.44, 0.96),
        rest_left=(0.09, 0.17, 0.95),
        rest_right=(0.09, -0.19, 0.95),
    ),
    "partner": Station(
        board=(0.79, 0.22, 0.98),
        bowl=(0.78, 0.48, 0.96),
        rest_left=(0.86, -0.18, 0.95),
        rest_right=(0.86, 0.19, 0.95),
    ),
}

#: Table-setting object spots are drawn from this box (the whole table top), metres.
TABLE_SETTING_ZONE: Final[tuple[tuple[float, float, float], tuple[float, float, float]]] = (
    (0.10, -0.60, 0.95),
    (0.85, 0.60, 1.00),
)
#: How far across the table (along x, from their own edge) each side reaches in table setting, metres.
TABLE_SETTING_REACH_X: Final[dict[str, tuple[float, float]]] = {
    "human": (0.05, 0.46),
    "partner": (0.49, 0.90),
}


def side_stance(side: str) -> tuple[tuple[float, float], float]:
    """Pelvis position ``(x, y)`` in metres and yaw in radians of the person on ``side``.

    Raises:
        ValueError: for a side other than ``"human"`` or ``"partner"``.
    """
    if side == "human":
        return HUMAN_STANCE, HUMAN_YAW
    if side == "partner":
        return PARTNER_STANCE, PARTNER_YAW
    raise ValueError(f"side must be 'human' or 'partner' (got {side!r})")
