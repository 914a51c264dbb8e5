"""``manicast run``: the closed loop live, from a human stream to an arm, recorded in the offline format.

What to start first: the mocap stream (Motive, or ``manicast stream --source FILE``) and the arm
(the Franka's FCI, or ``franka-sim``), then ``manicast run``. With ``--source replay:FILE`` and
``--robot sim`` nothing else is needed. The run ends after ``--duration`` seconds, when the stream
ends, or on Ctrl-C; with ``--record DIR`` (a new or empty directory, as every command's run
directory: :mod:`manicast.rundirs`) it writes ``DIR/run.npz`` (a
:class:`~manicast.sim.recording.Recording`, so the planning metrics apply; the safety watchdog's
events are in its metadata), ``DIR/live.json`` (the timing summary) and ``DIR/config.json`` (the
resolved :class:`~manicast.runtime.live.LiveConfig`). A safety watchdog
(:class:`~manicast.runtime.safety.SafetyWatchdog`) sits between the loop and the arm; ``--view``
serves a browser 3-D view of the run.

Risk-bounded planning, as ``eval plan``'s: with ``--calibration DIR ...`` (outputs of ``manicast
calibrate``) and ``--alpha A`` the forecaster plans around capsules inflated by its calibrated radii
at that level (``--adaptive``: adapted online from the stream, each forecast's truth scored as the
stream delivers it; :mod:`manicast.runtime.live_risk`). A forecaster that no calibration names is an
error, not a plain run.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

from manicast.conventions import TASK_CLI_NAMES

if TYPE_CHECKING:
    from manicast.runtime.live import LiveConfig


def register(groups: dict[str, argparse._SubParsersAction]) -> None:
    """Add the top-level ``run`` command."""
    p = groups[""].add_parser("run", help="run the closed loop live", description=__doc__.splitlines()[0])
    p.add_argument("--source", required=True, help="replay:FILE or natnet:HOST[:PORT] (or a registered kind)")
    p.add_argument("--robot", default="sim", help="sim (kinematic arm) or franka:HOST (or a registered kind)")
    natnet = p.add_argument_group("NatNet source (--source natnet:HOST[:PORT])")
    natnet.add_argument(
        "--up-axis",
        default=None,
        metavar="AXIS",
        help="the stream's up axis: y (Motive's default), z (manicast stream's)",
    )
    natnet.add_argument(
        "--local", default=None, metavar="ADDR", help="this machine's interface towards the server"
    )
    natnet.add_argument(
        "--multicast",
        nargs="?",
        const="",
        default=None,
        metavar="GROUP",
        help="receive frames by multicast (from GROUP; default group 239.255.42.99)",
    )
    natnet.add_argument(
        "--data-port",
        type=int,
        default=None,
        metavar="PORT",
        help="the multicast data port (Motive's default 1511)",
    )
    natnet.add_argument(
        "--skeleton-coordinates",
        choices=("global", "local"),
        default=None,
        help="a Motive skeleton's bone poses: global (default) or local (Motive's streaming setting)",
    )
    natnet.add_argument(
        "--track",
        choices=("auto", "marker_set", "skeleton"),
        default=None,
        help="what to track: a marker set, else a skeleton (auto, default), or only one of them",
    )
    natnet.add_argument(
        "--joint-map",
        default=None,
        metavar="FILE|PRESET",
        help="JSON object joint -> the stream's marker (marker set) or bone (skeleton) name, for "
        "the 7 forecast joints and WaistLBack, or a preset (comad, plug-in-gait, motive-skeleton); "
        "default: CoMaD's marker names, Motive's skeleton bones",
    )
    p.add_argument("--task", required=True, choices=TASK_CLI_NAMES, help="the task")
    p.add_argument("--forecaster", default="cvm", help="a checkpoint, cur, cvm or worst")
    p.add_argument("--duration", type=float, default=None, help="seconds to run (default: the stream's end)")
    p.add_argument("--episode", default=None, help="recording the task's scene/events come from (NatNet)")
    p.add_argument("--person", default=None, help="the partner's name (NatNet marker set)")
    p.add_argument(
        "--record",
        type=Path,
        default=None,
        help="write DIR/run.npz, live.json, config.json (a new or empty DIR)",
    )
    p.add_argument(
        "--view",
        type=int,
        nargs="?",
        const=8080,
        default=None,
        metavar="PORT",
        help="serve a live 3-D view (viser) on PORT (default 8080; 0: a free port)",
    )
    add_planner_arguments(p)
    p.add_argument(
        "--calibration", nargs="+", type=Path, default=(), metavar="DIR", help="manicast calibrate outputs"
    )
    p.add_argument("--alpha", type=float, default=None, help="miss level of the inflated capsules, e.g. 0.1")
    p.add_argument(
        "--adaptive", action="store_true", help="adapt the radii online from the stream (ACI by default)"
    )
    p.add_argument(
        "--stale-after",
        type=float,
        default=None,
        metavar="S",
        help="safety: brake after S s without a frame (0.05)",
    )
    p.add_argument(
        "--mpc-late-allowed",
        type=int,
        default=None,
        metavar="N",
        help="safety: brake on the (N+1)-th late MPC step in a row, or one over N+1 periods late (2)",
    )
    p.add_argument("--json", action="store_true", help="print the timing summary as JSON")
    p.set_defaults(handler=run)


def add_planner_arguments(p: argparse.ArgumentParser) -> None:
    """The planner's flags of ``run`` and ``bench runtime`` (``--set`` as in ``eval plan``)."""
    p.add_argument(
        "--particles",
        type=int,
        default=None,
        help="MPPI particles K (default: sized at start, the paper's 500 first; see --set sizing.*)",
    )
    p.add_argument(
        "--horizon",
        type=int,
        default=None,
        help="MPC horizon steps H (default: sized at start, the paper's 30 first; a given size is checked)",
    )
    p.add_argument("--seed", type=int, default=None, help="seed of the MPPI sampling (default 0)")
    p.add_argument("--threads", type=int, default=None, help="torch intra-op threads in the run (default 1)")
    p.add_argument(
        "--await-frame",
        type=float,
        default=None,
        metavar="S",
        help="an MPC tick waits for a frame due within S s of its start, and its forecast (0.004; 0: never)",
    )
    p.add_argument(
        "--await-forecast",
        type=float,
        default=None,
        metavar="S",
        help="and up to S s longer for a forecast in flight (0.002; 0 with --await-frame 0: no wait)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=(
            "set any field of the live run's config (LiveConfig): e.g. await_frame_s=0.003, "
            "safety.stale_after_s=0.1, sizing.margin=0.4, sizing.ladder=500x30,250x30,48x10, "
            "sizing.mode=off, or a planner field as in eval plan (planner. may be left out): "
            "mpc.costs.human_collision.weight=5000, clock.mpc_rate_hz=25; a field a live run does not "
            "read is refused (repeatable)"
        ),
    )


def live_key(key: str) -> str:
    """The :class:`~manicast.runtime.live.LiveConfig` key of a ``--set`` key.

    A key whose first part is a field of the live config stays; one that names a field of its
    planner (:class:`~manicast.sim.rollout.ClosedLoopConfig`: ``mpc``, ``clock``, ``settle_s``,
    ...) gets ``planner.`` in front, so the planner's keys are spelled as in ``eval plan``.
    """
    import dataclasses

    from manicast.runtime.live import LiveConfig
    from manicast.sim.rollout import ClosedLoopConfig

    head = key.split(".", 1)[0]
    live_fields = {f.name for f in dataclasses.fields(LiveConfig)}
    planner_fields = {f.name for f in dataclasses.fields(ClosedLoopConfig)}
    return key if head in live_fields or head not in planner_fields else f"planner.{key}"


def live_config(
    args: argparse.Namespace, duration_s: float | None, extra: dict[str, Any] | None = None
) -> LiveConfig:
    """The live run's config of the flags: the live defaults, the sugar flags, then every ``--set``.

    Without ``--particles`` / ``--horizon`` (or a ``--set`` of them) the planner is sized at the
    run's start (``sizing.mode`` ``ladder``: the largest particles x horizon of
    ``sizing.ladder``, the paper's 500 x 30 first, whose measured step fits the MPC period,
    :mod:`manicast.runtime.sizing`); with them the size given is kept and checked
    (``sizing.mode`` ``check``: a warning when it does not fit). ``--set sizing.mode=off``
    plans with the configured size unmeasured (:func:`manicast.runtime.live.live_planner`: 48
    particles, horizon 10 unless given). One torch thread. ``extra``: more sugar (dotted
    :class:`LiveConfig` key -> value, None: not given), e.g. :func:`risk_flags`.

    Raises:
        ValueError: for an unknown key, a field a live run does not read, or a bad value (named).
    """
    from manicast.config_overrides import apply_flags, parse_override
    from manicast.runtime.live import LiveConfig

    sugar = {
        "planner.mpc.mppi.num_particles": args.particles,
        "planner.mpc.mppi.horizon": args.horizon,
        "planner.mpc.mppi.seed": args.seed,
        "planner.threads": args.threads,
        "await_frame_s": args.await_frame,
        "await_forecast_s": args.await_forecast,
        "safety.stale_after_s": getattr(args, "stale_after", None),
        "safety.mpc_late_allowed": getattr(args, "mpc_late_allowed", None),
        **(extra or {}),
    }
    items = []
    sized_by_user = args.particles is not None or args.horizon is not None
    for item in args.set:
        key, value = parse_override(item)  # a key a live run does not read: LiveConfig.NOT_SETTABLE
        items.append(f"{live_key(key)}={value}")
        sized_by_user |= live_key(key) in SIZE_KEYS
    sugar["sizing.mode"] = "check" if sized_by_user else "ladder"  # a --set sizing.mode wins
    return apply_flags(LiveConfig(duration_s=duration_s), sugar, items)


#: The :class:`~manicast.runtime.live.LiveConfig` keys of the planner's size: one given by the
#: user is kept (and checked) instead of sized.
SIZE_KEYS = ("planner.mpc.mppi.num_particles", "planner.mpc.mppi.horizon")


def print_sizing(live: Any) -> None:
    """Say on stderr what the planner's sizing at start chose and why (nothing when not sized)."""
    import sys

    if live.sizing is not None:
        warn = "" if live.sizing.fits else "warning: "
        print(f"{warn}{live.sizing.describe()}", file=sys.stderr, flush=True)


def risk_flags(args: argparse.Namespace) -> dict[str, Any]:
    """The planner fields of ``--calibration``, ``--alpha`` and ``--adaptive`` (as ``eval plan``).

    Raises:
        ValueError: for ``--alpha`` without ``--calibration``; FileNotFoundError for a missing directory.
    """
    if args.alpha is not None and not args.calibration:
        raise ValueError("--alpha needs --calibration DIR (a manicast calibrate output)")
    for path in args.calibration:
        if not Path(path).exists():
            raise FileNotFoundError(f"{path}: --calibration: no such directory")
    return {
        "planner.calibrations": tuple(str(c) for c in args.calibration),
        "planner.alpha": args.alpha,
        "planner.adaptive": args.adaptive or None,
    }


def source_settings(args: argparse.Namespace) -> tuple[tuple[str, Any], ...]:
    """The NatNet source's settings of the flags given (``--up-axis``, ``--local``, ``--multicast``, ...)."""
    settings: list[tuple[str, Any]] = []
    for name in ("skeleton_coordinates", "track"):
        if getattr(args, name, None) is not None:
            settings.append((name, getattr(args, name)))
    if args.up_axis is not None:
        settings.append(("up_axis", args.up_axis))
    if args.local is not None:
        settings.append(("local", args.local))
    if getattr(args, "data_port", None) is not None:
        settings.append(("data_port", args.data_port))
    if args.multicast is not None:
        settings.append(("multicast", True))
        if args.multicast:
            settings.append(("multicast_group", args.multicast))
    if getattr(args, "joint_map", None) is not None:
        pairs = natnet_joint_pairs(args.joint_map)
        settings += [("joint_markers", pairs), ("joint_bones", pairs)]
    return tuple(settings)


def natnet_joint_pairs(spec: str) -> tuple[tuple[str, str], ...]:
    """``(joint, stream name)`` for each observation joint, from ``--joint-map FILE|PRESET``.

    One map serves both assets: the marker set's markers and the skeleton's bones are looked up by
    the same names (whichever the stream has; ``--track`` narrows it). Joints beyond the
    observation joints (a preset's ``Head``) are not streamed and are left out.

    Raises:
        DataError: for a file that is not a joint map or a map without a required joint.
    """
    from manicast.data.joint_maps import JOINT_MAP_PRESETS, resolve_joint_map
    from manicast.runtime.interfaces import OBSERVATION_JOINTS

    resolved = resolve_joint_map(spec)
    mapping = JOINT_MAP_PRESETS[resolved] if isinstance(resolved, str) else resolved
    assert mapping is not None  # resolve_joint_map returns None only for None
    return tuple((joint, mapping[joint]) for joint in OBSERVATION_JOINTS)


def run(args: argparse.Namespace) -> int:
    """Handler of ``run``."""
    from manicast.rundirs import check_run_dir, new_run_dir
    from manicast.runtime.session import RunSpec, close_run, open_run

    if args.record is not None:  # the one policy of run directories: a new or empty directory
        check_run_dir(args.record, "--record")
    config = live_config(args, args.duration, risk_flags(args))
    spec = RunSpec(
        source=args.source,
        robot=args.robot,
        task=args.task,
        forecaster=args.forecaster,
        episode=args.episode,
        person=args.person,
        live=config,
        source_settings=source_settings(args),
    )
    live, meta = open_run(spec, view_port=args.view)
    print_sizing(live)
    if live.view is not None:
        print(f"live view at {live.view.url}", flush=True)  # type: ignore[attr-defined]
    try:
        live.run()
    finally:
        close_run(live)
    meta["config"] = {"live": asdict(live.config)}
    rec = live.recording(meta)
    summary = rec.meta["live"]
    if args.record is not None:
        out = new_run_dir(args.record, "run")
        rec.save(out / "run.npz")
        (out / "live.json").write_text(json.dumps(summary, indent=1) + "\n", encoding="utf-8")
        (out / "config.json").write_text(json.dumps(meta["config"], indent=1) + "\n", encoding="utf-8")
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        stopped = int(rec.mode_mask("rest").sum()) if "rest" in rec.modes else 0
        latency = summary["frame_to_command_ms"]["p50"]
        print(
            f"{rec.num_steps} MPC steps, {summary['frames']} frames, {summary['forecasts']} forecasts; "
            f"missed MPC deadlines {summary['mpc_deadline_miss_percent']:.1f}%, "
            f"frame->command p50 {'n/a' if latency is None else f'{latency:.1f} ms'}; rest steps {stopped}"
            + (f"; recorded to {args.record}" if args.record is not None else "")
        )
    return 0
