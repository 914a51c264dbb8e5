"""Sphere collision models of the Franka arm (centres in link frames, radii in metres).

A robot made of spheres makes every distance query a point-to-primitive distance minus a radius,
which vectorises over thousands of sampled plans. STORM and cuRobo model the Franka this way; the
numbers here are our own: each set was fitted by a minimax cover (k-means seeds refined towards the
farthest point) of the surface of the collision meshes that ship with pybullet's ``panda.urdf``
(fingers included, fully open), with radii rounded up to 5 mm. ``tests/robot/test_robot_spheres.py``
checks that every mesh vertex lies inside a sphere of its link.

Two sets: :data:`FRANKA_SPHERES` (38 spheres, 3-6 per link, snug) for self-collision and
evaluation, and :data:`FRANKA_COARSE_SPHERES` (16 larger spheres, 1-2 per link) for the MPC's human
distance, where each sphere costs one distance per capsule, particle and horizon step.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

from manicast.robot.config import LINK_INDEX

#: Links that carry collision spheres, base to gripper; neighbours in this chain share a joint
#: (``hand`` is rigidly fixed to ``link7`` through the flange ``link8``).
SPHERE_LINKS: tuple[str, ...] = (
    "link0",
    "link1",
    "link2",
    "link3",
    "link4",
    "link5",
    "link6",
    "link7",
    "hand",
)

#: Link pairs checked for self-collision: the shoulder links against the forearm, wrist and hand,
#: the only non-adjacent pairs that can fold into each other. Chosen by sampling 20,000
#: configurations uniformly within the FR3 limits (as MoveIt's setup assistant does): every other
#: non-adjacent pair either never touched (e.g. ``link3``-``link6``, >= 0.1 m apart) or stayed
#: within 5 cm all the time (``link5``-``link7``, ``link5``-``hand``, ``link6``-``hand`` share the
#: wrist), where a distance carries no information, only a constant penalty.
#: ``tests/robot/test_robot_spheres.py`` re-checks both claims.
SELF_COLLISION_LINK_PAIRS: tuple[tuple[str, str], ...] = tuple(
    (a, b) for a in ("link0", "link1", "link2") for b in ("link5", "link6", "link7", "hand")
)


@dataclass(frozen=True)
class SphereModel:
    """Spheres rigidly attached to the arm's links.

    Attributes:
        name: a short label (``"fine"``, ``"coarse"``).
        spheres: one ``(link, (x, y, z), radius)`` per sphere, centre in the link frame in metres;
            spheres of one link are contiguous and links come in :data:`SPHERE_LINKS` order.
    """

    name: str
    spheres: tuple[tuple[str, tuple[float, float, float], float], ...]

    def __post_init__(self) -> None:
        if not self.spheres:
            raise ValueError(f"SphereModel {self.name!r}: spheres: empty (got {self.spheres!r})")
        last = -1
        for i, (link, centre, radius) in enumerate(self.spheres):
            if link not in SPHERE_LINKS:
                raise ValueError(
                    f"SphereModel {self.name!r}: spheres[{i}].link: unknown link, expected one of "
                    f"{SPHERE_LINKS} (got {link!r})"
                )
            order = SPHERE_LINKS.index(link)
            if order < last:
                raise ValueError(
                    f"SphereModel {self.name!r}: spheres[{i}].link: links must be contiguous and in "
                    f"chain order {SPHERE_LINKS} (got {link!r} after {SPHERE_LINKS[last]!r})"
                )
            last = order
            if len(centre) != 3:
                raise ValueError(
                    f"SphereModel {self.name!r}: spheres[{i}].centre: expected 3 numbers (got {centre!r})"
                )
            if not radius > 0:
                raise ValueError(
                    f"SphereModel {self.name!r}: spheres[{i}].radius: must be positive (got {radius!r})"
                )

    @property
    def num_spheres(self) -> int:
        """Number of spheres ``S``."""
        return len(self.spheres)

    @property
    def links(self) -> tuple[str, ...]:
        """Link name of each sphere ``(S,)``."""
        return tuple(s[0] for s in self.spheres)

    @property
    def frame_indices(self) -> tuple[int, ...]:
        """Index of each sphere's link in :data:`~manicast.robot.config.LINK_NAMES` ``(S,)``."""
        return tuple(LINK_INDEX[s[0]] for s in self.spheres)

    @property
    def centres(self) -> tuple[tuple[float, float, float], ...]:
        """Sphere centres in their link frames ``(S, 3)``, metres."""
        return tuple((float(c[0]), float(c[1]), float(c[2])) for _, c, _ in self.spheres)

    @property
    def radii(self) -> tuple[float, ...]:
        """Sphere radii ``(S,)``, metres."""
        return tuple(float(s[2]) for s in self.spheres)

    @cached_property
    def moving(self) -> tuple[int, ...]:
        """Indices of spheres on links that move (all but ``link0``): the ones a human can push."""
        return tuple(i for i, link in enumerate(self.links) if link != "link0")

    def link_slices(self) -> dict[str, tuple[int, int]]:
        """``link -> (start, stop)`` index range of that link's spheres."""
        out: dict[str, tuple[int, int]] = {}
        for i, link in enumerate(self.links):
            start, _ = out.get(link, (i, i))
            out[link] = (start, i + 1)
        return out

    @cached_property
    def self_collision_pairs(self) -> tuple[tuple[int, int], ...]:
        """Sphere index pairs ``(i, j)``, ``i < j``, checked for self-collision.

        Every pair of spheres on the links of one entry of :data:`SELF_COLLISION_LINK_PAIRS`.
        """
        checked = {frozenset(p) for p in SELF_COLLISION_LINK_PAIRS}
        links = self.links
        pairs = []
        for i in range(len(links)):
            for j in range(i + 1, len(links)):
                if frozenset((links[i], links[j])) in checked:
                    pairs.append((i, j))
        return tuple(pairs)


#: Snug set: 38 spheres (3-6 per link).
FRANKA_SPHERES = SphereModel(
    name="fine",
    spheres=(
        ("link0", (-0.006, 0.002, 0.002), 0.100),
        ("link0", (-0.006, -0.007, 0.073), 0.095),
        ("link0", (-0.076, -0.004, 0.010), 0.095),
        ("link1", (0.002, -0.054, 0.004), 0.080),
        ("link1", (0.001, 0.000, -0.143), 0.080),
        ("link1", (0.005, -0.061, -0.072), 0.080),
        ("link1", (0.003, -0.004, -0.040), 0.080),
        ("link2", (0.003, -0.143, 0.001), 0.080),
        ("link2", (-0.001, 0.003, 0.056), 0.080),
        ("link2", (0.002, -0.043, 0.004), 0.080),
        ("link2", (-0.006, -0.067, 0.068), 0.080),
        ("link3", (0.064, 0.036, -0.055), 0.075),
        ("link3", (0.031, 0.027, -0.020), 0.075),
        ("link3", (0.084, 0.042, -0.002), 0.075),
        ("link3", (0.005, -0.002, -0.082), 0.075),
        ("link4", (0.000, 0.000, 0.042), 0.075),
        ("link4", (-0.022, 0.058, 0.036), 0.075),
        ("link4", (-0.050, 0.019, 0.032), 0.075),
        ("link4", (-0.081, 0.082, 0.003), 0.075),
        ("link5", (0.000, 0.064, -0.002), 0.070),
        ("link5", (-0.002, 0.081, -0.081), 0.070),
        ("link5", (0.003, 0.062, -0.182), 0.070),
        ("link5", (0.001, 0.001, -0.220), 0.070),
        ("link5", (0.003, 0.019, -0.140), 0.070),
        ("link5", (0.002, 0.019, -0.057), 0.070),
        ("link6", (0.081, 0.039, -0.003), 0.060),
        ("link6", (0.003, -0.003, 0.005), 0.060),
        ("link6", (0.088, -0.023, 0.001), 0.060),
        ("link6", (0.026, 0.012, 0.018), 0.060),
        ("link7", (0.034, 0.040, 0.080), 0.050),
        ("link7", (-0.022, 0.004, 0.073), 0.050),
        ("link7", (0.014, -0.020, 0.076), 0.050),
        ("hand", (0.000, -0.070, 0.009), 0.050),
        ("hand", (0.000, 0.070, 0.032), 0.050),
        ("hand", (0.000, -0.028, 0.022), 0.050),
        ("hand", (0.000, 0.028, 0.005), 0.050),
        ("hand", (0.000, -0.067, 0.075), 0.050),
        ("hand", (0.001, 0.022, 0.080), 0.050),
    ),
)

#: Coarse set: 16 larger spheres (1-2 per link), for the MPC's human-distance term.
FRANKA_COARSE_SPHERES = SphereModel(
    name="coarse",
    spheres=(
        ("link0", (-0.044, 0.002, 0.053), 0.135),
        ("link1", (0.002, -0.046, -0.020), 0.095),
        ("link1", (-0.001, -0.008, -0.126), 0.095),
        ("link2", (0.001, -0.019, 0.046), 0.095),
        ("link2", (0.001, -0.129, 0.008), 0.095),
        ("link3", (0.010, 0.000, -0.076), 0.085),
        ("link3", (0.070, 0.040, -0.014), 0.085),
        ("link4", (-0.071, 0.074, 0.006), 0.085),
        ("link4", (-0.010, 0.008, 0.038), 0.085),
        ("link5", (-0.001, 0.060, -0.041), 0.105),
        ("link5", (-0.001, 0.020, -0.190), 0.105),
        ("link6", (0.089, 0.010, -0.001), 0.080),
        ("link6", (0.019, 0.014, 0.003), 0.080),
        ("link7", (0.011, 0.012, 0.085), 0.080),
        ("hand", (0.000, -0.052, 0.038), 0.080),
        ("hand", (0.000, 0.034, 0.042), 0.075),
    ),
)

#: Sphere models by name (``"fine"``, ``"coarse"``).
SPHERE_MODELS: dict[str, SphereModel] = {
    FRANKA_SPHERES.name: FRANKA_SPHERES,
    FRANKA_COARSE_SPHERES.name: FRANKA_COARSE_SPHERES,
}
