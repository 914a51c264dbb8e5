"""``manicast bench runtime``: a NatNet replay through the whole live loop on this machine.

Starts ``manicast stream``'s server in a child process (loopback) on ``--source`` (a stirring
recording, e.g. one of ``manicast data generate``), connects the NatNet source, and
runs the live loop (stream, forecaster, MPC threads) with the kinematic arm for ``--duration``
seconds. Reports the deadline-miss rates of the 120 Hz forecaster and the 50 Hz MPC, the latency
from a mocap frame's arrival to the command planned with its forecast (p50/p99, ms) and the
process's CPU share (CPU seconds per wall second, all threads), the planner's step time (p50/p99,
ms), the planner's size (``particles``, ``horizon``: sized at start unless given,
``planner_sizing``: what was measured and why that size, :mod:`manicast.runtime.sizing`) and the
share of the run (from the watchdog's first resume) the watchdog kept the arm braking
or holding (``safety_stopped_percent``). ``latency_parts_ms`` splits the latency (p50/p99 of each
part, ms): ``frame_to_ready`` (frame arrival -> its forecast offered), ``ready_to_tick`` (offered
-> the step started, after the tick's bounded wait), ``tick_to_command`` (the step, command sent)
and ``tick_late`` (a tick's start after its scheduled time, the wait included).
"""

from __future__ import annotations

import argparse
import gc
import json
import multiprocessing
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from manicast.cli.run import add_planner_arguments, live_config, print_sizing

#: How long the stream's child process may take to start serving (it imports manicast), seconds.
STREAM_START_TIMEOUT_S = 120.0


def register(groups: dict[str, argparse._SubParsersAction]) -> None:
    """Add ``bench runtime``."""
    p = groups["bench"].add_parser(
        "runtime", help="the live loop's deadlines and latency", description=__doc__
    )
    p.add_argument("--source", type=Path, required=True, help="a stirring recording to stream (any format)")
    p.add_argument("--duration", type=float, default=10.0, help="seconds of live loop")
    p.add_argument("--forecaster", default="cvm", help="a checkpoint, cur, cvm or worst")
    add_planner_arguments(p)
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(handler=run)


def serve_stream(source: str, port_out: Any, stop: Any) -> None:
    """A child process's body: ``manicast stream`` of ``source`` on loopback until ``stop`` is set.

    Sends ``(command port, stream length s)`` through ``port_out`` once it serves. The objects
    that exist before it serves are frozen (``gc.freeze``): a full collection of them (the
    imports' few hundred thousand objects) took 89-96 ms in this child and, falling inside a
    run, stalled the stream for that long (the watchdog's stale limit is 50 ms), once a run.
    """
    from manicast.runtime.natnet_server import NatNetServer, StreamConfig
    from manicast.runtime.session import load_episode

    episode = load_episode(source)
    gc.collect()
    gc.freeze()
    with NatNetServer(episode, StreamConfig(command_port=0)) as server:
        port_out.send((server.port, server.num_stream_frames / server.rate_hz))
        stop.wait()


@contextmanager
def stream_process(source: Path) -> Iterator[tuple[int, float]]:
    """``manicast stream`` of ``source`` in a child process: ``(port, stream length s)``; stopped after.

    Its own process, as a real mocap system is its own machine: encoding a frame takes about
    0.3 ms of Python, which in the loop's process would take the interpreter from the loop.
    """
    ctx = multiprocessing.get_context("spawn")
    receive, send = ctx.Pipe(duplex=False)
    stop = ctx.Event()
    child = ctx.Process(
        target=serve_stream, args=(str(source), send, stop), name="manicast-stream", daemon=True
    )
    child.start()
    try:
        if not receive.poll(STREAM_START_TIMEOUT_S):
            raise TimeoutError(f"manicast stream of {source} did not start in {STREAM_START_TIMEOUT_S:g} s")
        yield receive.recv()
    finally:
        stop.set()
        child.join(5.0)
        if child.is_alive():
            child.terminate()
            child.join(5.0)


def run(args: argparse.Namespace) -> int:
    """Handler of ``bench runtime``."""
    from manicast.runtime.safety import SafetyWatchdog
    from manicast.runtime.session import RunSpec, close_run, load_episode, open_run, size_run

    config = live_config(args, args.duration)
    source = args.source
    load_episode(source)  # a bad file fails here, with its own message
    # Sized before the stream starts (the recording streams once; the sizing takes seconds).
    sizing = size_run(
        RunSpec(
            source="natnet:127.0.0.1",
            task="stirring",
            forecaster=args.forecaster,
            episode=str(source),
            live=config,
        )
    )
    with stream_process(source) as (port, length_s):
        if args.duration + config.settle_s > length_s:
            raise ValueError(
                f"--duration {args.duration:g} s: the recording {source} streams {length_s:.2f} s, less "
                f"than the duration plus the {config.settle_s:g} s settle (after its end every "
                "command would plan with an ever older forecast); use a shorter duration"
            )
        spec = RunSpec(
            source=f"natnet:127.0.0.1:{port}",
            task="stirring",
            forecaster=args.forecaster,
            episode=str(source),
            live=config,
        )
        live, _ = open_run(spec, sizing=sizing)
        print_sizing(live)
        cpu0, wall0 = os.times(), time.perf_counter()
        watchdog = live.safety if isinstance(live.safety, SafetyWatchdog) else None
        try:
            live.run()
            # The run's end: after it the stream is no longer read, and the watchdog rightly brakes.
            end_s = None if watchdog is None else watchdog.clock()
        finally:
            close_run(live)
        cpu1, wall = os.times(), time.perf_counter() - wall0
    summary = live.record.summary()
    stopped = None if watchdog is None else watchdog.stopped_share(end_s)
    summary["safety_stopped_percent"] = None if stopped is None else 100.0 * stopped
    summary["cpu_share"] = ((cpu1.user - cpu0.user) + (cpu1.system - cpu0.system)) / wall
    summary["cores"] = os.cpu_count()
    mppi = live.config.planner.mpc.mppi  # the size at the end (a run sized by the ladder may step down)
    summary["particles"], summary["horizon"] = mppi.num_particles, mppi.horizon
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        lat, s = summary["frame_to_command_ms"], summary
        parts = ", ".join(
            f"{k} p99 {v['p99']:.1f}" for k, v in s["latency_parts_ms"].items() if v["p99"] is not None
        )
        print(
            f"MPC deadline misses {s['mpc_deadline_miss_percent']:.2f}% of {s['mpc_ticks']} ticks; "
            f"forecast deadline misses {s['forecast_deadline_miss_percent']:.2f}% of {s['frames']} frames; "
            f"frame->command p50 {lat['p50']:.1f} ms, p99 {lat['p99']:.1f} ms ({parts} ms); "
            f"CPU share {s['cpu_share']:.2f} of {s['cores']} cores; planner {s['particles']} x "
            f"{s['horizon']}, step p50 {s['mpc_step_ms']['p50']:.1f} ms, p99 {s['mpc_step_ms']['p99']:.1f} ms"
        )
        for down in (s.get("planner_sizing") or {}).get("steps_down", []):
            print(
                f"stepped down {down['from']} -> {down['to']} at tick {down['tick']} "
                f"({down['missed_in_window']} of {down['window']} deadlines missed)"
            )
    return 0
