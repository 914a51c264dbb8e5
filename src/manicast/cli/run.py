"""``manicast run``: the closed loop live, from a human stream to an arm, recorded in the offline format.

What to start first: the mocap stream (Motive, or ``manicast stream --source FILE``) and the arm
(the Franka's FCI, or ``franka-sim``), then ``manicast run``. With ``--source replay:FILE`` and
``--robot sim`` nothing else is needed. The run ends after ``--duration`` seconds, when the stream
ends, or on Ctrl-C; with ``--record DIR`` it writes ``DIR/run.npz`` (a
:class:`~manicast.sim.recording.Recording`, so the planning metrics apply; the safety watchdog's
events are in its metadata) and ``DIR/live.json``. A safety watchdog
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
    from manicast.sim.rollout import ClosedLoopConfig


def register(groups: dict[str, argparse._SubParsersAction]) -> None:
    """Add the top-level ``run`` command."""
    p = groups[""].add_parser("run", help="run the closed loop live", description=__doc__.splitlines()[0])
    p.add_argument("--source", required=True, help="replay:FILE or natnet:HOST[:PORT]")
    p.add_argument("--robot", default="sim", help="sim (kinematic arm) or franka:HOST")
    p.add_argument("--task", required=True, choices=TASK_CLI_NAMES, help="the task")
    p.add_argument("--forecaster", default="cvm", help="a checkpoint, cur, cvm or worst")
    p.add_argument("--duration", type=float, default=None, help="seconds to run (default: the stream's end)")
    p.add_argument("--episode", default=None, help="recording the task's scene/events come from (NatNet)")
    p.add_argument("--person", default=None, help="the partner's name (NatNet marker set)")
    p.add_argument("--record", type=Path, default=None, help="write DIR/run.npz and DIR/live.json")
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
        "--mpc-deadline",
        type=float,
        default=None,
        metavar="S",
        help="safety: an MPC step over S s is late (0.02)",
    )
    p.add_argument(
        "--mpc-late-allowed",
        type=int,
        default=None,
        metavar="N",
        help="safety: brake on the (N+1)-th late MPC step in a row, or one over N+1 deadlines (2)",
    )
    p.add_argument("--json", action="store_true", help="print the timing summary as JSON")
    p.set_defaults(handler=run)


def add_planner_arguments(p: argparse.ArgumentParser) -> None:
    """The planner's flags of ``run`` and ``bench runtime`` (``--set`` as in ``eval plan``)."""
    p.add_argument(
        "--particles", type=int, default=None, help="MPPI particles K (live default 48; the paper: 500)"
    )
    p.add_argument(
        "--horizon", type=int, default=None, help="MPC horizon steps H of 20 ms (live default 10; paper: 30)"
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
        help="set any closed-loop config field, e.g. mpc.costs.human_collision.weight=5000 (repeatable)",
    )


def planner_config(args: argparse.Namespace, extra: dict[str, Any] | None = None) -> ClosedLoopConfig:
    """The closed-loop config of the flags: the live planner size, the sugar flags, then every ``--set``.

    ``extra``: more sugar (dotted key -> value, None: not given), e.g. :func:`risk_flags`.

    Without ``--particles`` / ``--horizon`` (or a ``--set`` of them) the planner has the live size
    (:func:`manicast.runtime.live.live_planner`: 48 particles, horizon 10), not the paper's 500
    particles and horizon 30 (docs/live.md: too slow for 50 Hz on 2 CPU cores).

    Raises:
        ValueError: for an unknown key or a bad value (named).
    """
    from manicast.config_overrides import apply_flags
    from manicast.runtime.live import live_planner

    sugar = {
        "mpc.mppi.num_particles": args.particles,
        "mpc.mppi.horizon": args.horizon,
        "mpc.mppi.seed": args.seed,
        "threads": args.threads,
        **(extra or {}),
    }
    return apply_flags(live_planner(), sugar, args.set)


def risk_flags(args: argparse.Namespace) -> dict[str, Any]:
    """The closed-loop fields of ``--calibration``, ``--alpha`` and ``--adaptive`` (as ``eval plan``).

    Raises:
        ValueError: for ``--alpha`` without ``--calibration``; FileNotFoundError for a missing directory.
    """
    if args.alpha is not None and not args.calibration:
        raise ValueError("--alpha needs --calibration DIR (a manicast calibrate output)")
    for path in args.calibration:
        if not Path(path).exists():
            raise FileNotFoundError(f"{path}: --calibration: no such directory")
    return {
        "calibrations": tuple(str(c) for c in args.calibration),
        "alpha": args.alpha,
        "adaptive": args.adaptive or None,
    }


def live_config(args: argparse.Namespace, duration_s: float | None) -> LiveConfig:
    """The live run's pacing for ``duration_s`` seconds, with the flags' threads and tick wait.

    ``--threads``, ``--await-frame`` and ``--await-forecast`` set its torch threads and the MPC
    tick's wait; an absent flag leaves :class:`LiveConfig`'s default.

    Raises:
        ValueError: for a value :class:`LiveConfig` refuses (named).
    """
    from manicast.runtime.live import LiveConfig

    flags = {
        "torch_threads": args.threads,
        "await_frame_s": args.await_frame,
        "await_forecast_s": args.await_forecast,
    }
    return LiveConfig(duration_s=duration_s, **{k: v for k, v in flags.items() if v is not None})


def run(args: argparse.Namespace) -> int:
    """Handler of ``run``."""
    from manicast.runtime.session import RunSpec, close_run, open_run

    if args.record is not None and (args.record / "run.npz").exists():
        raise ValueError(f"--record {args.record}: run.npz exists already (a run is never overwritten)")
    closed = planner_config(args, risk_flags(args))
    spec = RunSpec(
        source=args.source,
        robot=args.robot,
        task=args.task,
        forecaster=args.forecaster,
        episode=args.episode,
        person=args.person,
        closed_loop=closed,
        live=live_config(args, args.duration),
    )
    from manicast.runtime.safety import SafetyConfig

    knobs = {
        "stale_after_s": args.stale_after,
        "mpc_deadline_s": args.mpc_deadline,
        "mpc_late_allowed": args.mpc_late_allowed,
    }
    safety = SafetyConfig(**{k: v for k, v in knobs.items() if v is not None})
    live, meta = open_run(spec, safety=safety, view_port=args.view)
    if live.view is not None:
        print(f"live view at {live.view.url}", flush=True)  # type: ignore[attr-defined]
    try:
        live.run()
    finally:
        close_run(live)
    meta["config"] = {"closed_loop": asdict(closed), "live": asdict(live.config)}
    rec = live.recording(meta)
    summary = rec.meta["live"]
    if args.record is not None:
        rec.save(args.record / "run.npz")
        (args.record / "live.json").write_text(json.dumps(summary, indent=1) + "\n", encoding="utf-8")
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        stopped = int(rec.mode_mask("rest").sum()) if "rest" in rec.modes else 0
        print(
            f"{rec.num_steps} MPC steps, {summary['frames']} frames, {summary['forecasts']} forecasts; "
            f"missed MPC deadlines {summary['mpc_deadline_miss_percent']:.1f}%, "
            f"frame->command p50 {summary['frame_to_command_ms']['p50']:.1f} ms; rest steps {stopped}"
            + (f"; recorded to {args.record}" if args.record is not None else "")
        )
    return 0
