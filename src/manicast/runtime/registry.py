"""Arms and human sources, found by name: ``--robot NAME[:ADDRESS]`` and ``--source NAME:ADDRESS``.

As tasks, costs and forecasters are: each kind is registered once with how it opens and, for a
source, the config its settings go to. Built in:

* arms: ``sim`` (the kinematic arm, :class:`~manicast.sim.arm.KinematicArm`) and ``franka:HOST``
  (a Franka FR3 over libfranka, :class:`~manicast.runtime.franka_arm.FrankaArm`: first moved to
  the task's start configuration, waiting there);
* sources: ``replay:FILE`` (a recording replayed in this process at its own rate) and
  ``natnet:HOST[:PORT]`` (an OptiTrack NatNet server: Motive, or ``manicast stream``; settings:
  the fields of :class:`~manicast.runtime.natnet_source.NatNetSourceConfig`, e.g. ``up_axis``,
  ``local``, ``multicast``).

A third party adds one with :func:`register_arm` / :func:`register_source` (e.g. ``--robot
myarm:10.0.0.3``); nothing in the runtime names an arm or a source kind otherwise. What the loop
needs to know of an arm it reads from the arm's declared
:class:`~manicast.runtime.interfaces.ArmCapabilities`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from manicast.runtime.interfaces import Arm, HumanSource

if TYPE_CHECKING:
    from manicast.data.episode import Episode
    from manicast.robot.config import FrankaConfig
    from manicast.tasks.base import CollaborativeTask


@dataclass(frozen=True)
class ArmContext:
    """What an arm's opener gets besides its address.

    Attributes:
        task: the run's task.
        robot: the planner's robot (base placement and limits).
        period_s: the run's MPC period, seconds.
        start_q: ``(D,)`` the task's start configuration, rad (inverse kinematics of its start).
        timeout_s: how long the opener may take to reach the start, seconds.
    """

    task: CollaborativeTask
    robot: FrankaConfig
    period_s: float
    start_q: Any
    timeout_s: float = 30.0


@dataclass(frozen=True)
class SourceContext:
    """What a source's opener gets besides its address.

    Attributes:
        partner: the tracked person's name (None: the source's choice).
        episode: the run's recording (the replayed file's first episode, or ``--episode``), or None.
        settings: the source's settings (field -> value of its ``config_type``), e.g. ``up_axis``.
        timeout_s: how long to wait for the source's first description (e.g. NatNet's model), s.
    """

    partner: str | None
    episode: Episode | None
    settings: Mapping[str, Any]
    timeout_s: float = 10.0


@dataclass(frozen=True)
class ArmKind:
    """A registered arm.

    Attributes:
        name: the ``--robot`` prefix.
        open: ``(address, context) -> Arm`` at the task's start configuration (address: the text
            after ``name:``, empty without one).
        usage: the spelling for messages, e.g. ``franka:HOST``.
    """

    name: str
    open: Callable[[str, ArmContext], Arm]
    usage: str


@dataclass(frozen=True)
class SourceKind:
    """A registered human source.

    Attributes:
        name: the ``--source`` prefix.
        open: ``(address, context) -> HumanSource`` (connected, ready to poll).
        usage: the spelling for messages, e.g. ``natnet:HOST[:PORT]``.
        settings: the settings it takes (field names of its config; others are refused).
        needs_episode: a replayed recording: the task is built from the address's file.
    """

    name: str
    open: Callable[[str, SourceContext], HumanSource]
    usage: str
    settings: tuple[str, ...] = ()
    needs_episode: bool = False


_ARMS: dict[str, ArmKind] = {}
_SOURCES: dict[str, SourceKind] = {}


def register_arm(kind: ArmKind) -> ArmKind:
    """Add an arm kind (``--robot NAME[:ADDRESS]``); returns it.

    Raises:
        ValueError: when the name is taken or malformed.
    """
    _check_name(kind.name, _ARMS, "arm")
    _ARMS[kind.name] = kind
    return kind


def register_source(kind: SourceKind) -> SourceKind:
    """Add a human-source kind (``--source NAME:ADDRESS``); returns it.

    Raises:
        ValueError: when the name is taken or malformed.
    """
    _check_name(kind.name, _SOURCES, "source")
    _SOURCES[kind.name] = kind
    return kind


def unregister_arm(name: str) -> None:
    """Remove an arm kind (a test's); unknown names are ignored."""
    _ARMS.pop(name, None)


def unregister_source(name: str) -> None:
    """Remove a source kind (a test's); unknown names are ignored."""
    _SOURCES.pop(name, None)


def _check_name(name: str, table: Mapping[str, Any], what: str) -> None:
    if not name or ":" in name or name != name.strip().lower():
        raise ValueError(f"register_{what}: name must be lower case, without ':' (got {name!r})")
    if name in table:
        raise ValueError(f"register_{what}: {name!r} is registered already")


def arm_kind(spec: str) -> tuple[ArmKind, str]:
    """The arm kind and address of ``--robot`` ``spec`` (``NAME`` or ``NAME:ADDRESS``).

    Raises:
        ValueError: for an unknown kind, naming the registered ones.
    """
    name, _, address = str(spec).partition(":")
    if name not in _ARMS:
        known = " or ".join(k.usage for k in _ARMS.values())
        raise ValueError(f"robot: expected {known} (got {spec!r})")
    return _ARMS[name], address


def source_kind(spec: str) -> tuple[SourceKind, str]:
    """The source kind and address of ``--source`` ``spec`` (``NAME:ADDRESS``).

    Raises:
        ValueError: for an unknown kind or a missing address, naming the registered ones.
    """
    name, sep, address = str(spec).partition(":")
    if name not in _SOURCES or not sep or not address:
        known = " or ".join(k.usage for k in _SOURCES.values())
        raise ValueError(f"source: expected {known} (got {spec!r})")
    return _SOURCES[name], address


def arm_names() -> tuple[str, ...]:
    """The registered arm kinds' names."""
    return tuple(_ARMS)


def source_names() -> tuple[str, ...]:
    """The registered source kinds' names."""
    return tuple(_SOURCES)


# ---------------------------------------------------------------------------- built-in kinds
def check_marker_set(source: Any, address: str, timeout_s: float) -> None:
    """Wait up to ``timeout_s`` s for the stream's model definition; refuse it when nothing fits.

    The source decides what it tracks from the model definition (a marker set holding the mapped
    markers, else a Motive skeleton holding the mapped bones, named by ``marker_set`` or the
    first that fits: :class:`~manicast.runtime.natnet_source.NatNetHumanSource`); this only waits
    for that decision and turns "nothing fits" into an error that lists the stream's assets.

    Args:
        source: a connected :class:`~manicast.runtime.natnet_source.NatNetHumanSource`.
        address: the source's spec, for the message.
        timeout_s: seconds to wait for the model definition.

    Raises:
        ValueError: nothing in the model fits: no marker set or skeleton of the configured name
            (``--person``), or, without a name, none holding every mapped marker or bone; the
            message lists the stream's marker sets and skeletons.
        TimeoutError: no model definition came in time.
    """
    if not source.described.wait(timeout_s):
        raise TimeoutError(f"{address}: no model definition from the NatNet server in {timeout_s:g} s")
    if source.tracking is not None:
        return
    config = source.config
    sets = ", ".join(f"{n!r} ({len(m)} markers)" for n, m in sorted(source.marker_sets.items())) or "none"
    skeletons = ", ".join(f"{n!r} ({len(b)} bones)" for n, b in sorted(source.skeletons.items())) or "none"
    listing = f"marker sets: {sets}; skeletons: {skeletons}"
    name = config.marker_set
    if name is not None:
        if name in source.marker_sets:
            lacks = f"marker set {name!r} lacks markers of {sorted(config.markers)}"
        elif name in source.skeletons:
            lacks = f"skeleton {name!r} lacks bones of {sorted(set(config.bones))}"
        else:
            lacks = f"the stream has no marker set or skeleton {name!r}"
        raise ValueError(f"{address}: --person {name}: {lacks} (it has {listing})")
    raise ValueError(
        f"{address}: no marker set of the stream holds the tracked markers {sorted(config.markers)} "
        f"and no skeleton the bones {sorted(set(config.bones))} (it has {listing}); name one with --person"
    )


def _open_sim(address: str, context: ArmContext) -> Arm:
    from manicast.sim.arm import KinematicArm

    if address:
        raise ValueError(f"robot: sim takes no address (got sim:{address})")
    arm = KinematicArm(context.robot, context.period_s)
    arm.reset(context.start_q)
    return arm


def _open_franka(address: str, context: ArmContext) -> Arm:
    from manicast.runtime.franka_arm import FrankaArm, FrankaArmConfig

    if not address:
        raise ValueError("robot: franka needs the robot's address, franka:HOST")
    arm = FrankaArm(FrankaArmConfig(host=address)).connect()
    arm.command(context.start_q)
    if not arm.wait_until(context.start_q, 0.02, timeout_s=context.timeout_s):
        arm.close()
        raise TimeoutError(
            f"franka:{address}: the arm did not reach the start configuration in {context.timeout_s:g} s"
        )
    return arm


def _open_replay(address: str, context: SourceContext) -> HumanSource:
    from manicast.sim.playback import Playback, PlaybackSource

    assert context.episode is not None and context.partner is not None  # the session built them
    return PlaybackSource(Playback(context.episode, context.partner))


def _open_natnet(address: str, context: SourceContext) -> HumanSource:
    from manicast.config_overrides import apply_values
    from manicast.runtime.natnet_source import NatNetHumanSource, NatNetSourceConfig

    host, _, port = address.partition(":")
    if port and not port.isdigit():
        raise ValueError(f"source: port must be a number (got {port!r} in natnet:{address})")
    base = NatNetSourceConfig(server=host, command_port=int(port or 1510), marker_set=context.partner)
    config = apply_values(base, dict(context.settings))
    source = NatNetHumanSource(config).connect()
    try:
        check_marker_set(source, f"natnet:{address}", context.timeout_s)
    except BaseException:
        source.close()
        raise
    return source


register_arm(ArmKind("sim", _open_sim, "sim"))
register_arm(ArmKind("franka", _open_franka, "franka:HOST"))
register_source(SourceKind("replay", _open_replay, "replay:FILE", needs_episode=True))
register_source(
    SourceKind(
        "natnet",
        _open_natnet,
        "natnet:HOST[:PORT]",
        settings=(
            "local",
            "data_port",
            "multicast",
            "multicast_group",
            "up_axis",
            "max_lateness_s",
            "skeleton_coordinates",
            "track",
            "joint_markers",
            "joint_bones",
        ),
    )
)
