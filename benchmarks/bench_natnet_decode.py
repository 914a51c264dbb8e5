"""Benchmark: decoding a NatNet stream frame, and what the decoding thread costs the planner beside it.

Usage::

    python benchmarks/bench_natnet_decode.py [--json] [--steps 300] [--frames 400]

The frames are what ``manicast stream`` sends for a generated stirring episode (two people, each a
25-marker set, and their 50 labeled markers; NatNet 4.1). In this one process:

* ``decode``: one frame decoded by the ``natnet`` package (the baseline, on the source's strict
  buffer) and by :func:`manicast.runtime.natnet_frames.decode_frame` (median over every frame,
  ``--repeats`` passes, variants interleaved);
* ``beside the planner``: the live run's planner step at 500 particles x 30 steps (the sizing
  probe's closed loop, :class:`manicast.runtime.sizing.StepProbe`, one torch thread) timed alone,
  then with a thread that decodes one packet every 1/120 s as the NatNet source's thread does,
  with each decoder (``--steps`` timed steps each; the order alone, natnet, fast, repeated twice).

Ratios are manicast / natnet (below 1 is faster). A thread that holds Python's GIL for the decode
takes the interpreter from the planner each time one of the planner's operations hands it back.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

STREAM_RATE_HZ = 120.0


def stream_packets(frames: int) -> tuple[list[bytes], Any]:
    """``frames`` NAT_FRAMEOFDATA packets of a generated stirring episode, and the episode."""
    from manicast.data.synth.generate import generate_episode, participants
    from manicast.runtime.natnet_server import NatNetServer, StreamConfig

    episode = generate_episode("reactive_stirring", 0, participants(0), seed=0).episode
    server = NatNetServer(episode, StreamConfig(command_port=0))
    return [server.frame_packet(k) for k in range(frames)], episode


def natnet_decoder() -> Callable[[bytes], Any]:
    """The baseline: the ``natnet`` package's frame decoder on the source's strict buffer (4.1)."""
    import natnet

    from manicast.runtime.natnet_source import _strict_buffer_type

    buffer_type, version = _strict_buffer_type(natnet), natnet.Version(4, 1)

    def decode(packet: bytes) -> Any:
        buffer = buffer_type(packet)
        buffer.pointer = 4
        return natnet.DataFrame.read_from_buffer(buffer, version)

    return decode


def fast_decoder() -> Callable[[bytes], Any]:
    from manicast.runtime.natnet_frames import decode_frame

    return lambda packet: decode_frame(packet, (4, 1))


def time_decoders(packets: list[bytes], repeats: int) -> dict[str, float]:
    """Median decode time per frame, ms, of each decoder."""
    decoders = {"natnet": natnet_decoder(), "manicast": fast_decoder()}
    times: dict[str, list[float]] = {name: [] for name in decoders}
    for _ in range(repeats):
        for name, decode in decoders.items():
            for packet in packets:
                start = time.perf_counter()
                decode(packet)
                times[name].append(time.perf_counter() - start)
    return {name: 1000.0 * statistics.median(t) for name, t in times.items()}


def planner_probe(episode_path: Path, steps: int) -> Any:
    """The sizing probe of a stirring run (its task, costs and planner), timing ``steps`` steps."""
    from manicast.runtime.live import LiveConfig
    from manicast.runtime.session import RunSpec, build_task
    from manicast.runtime.sizing import StepProbe
    from manicast.sim.rollout import robot_config

    spec = RunSpec(source="natnet:127.0.0.1", task="stirring", episode=str(episode_path), live=LiveConfig())
    task, _, _ = build_task(spec)
    robot = robot_config(task.scene.robot_base, spec.live.planner.mpc.robot)
    return StepProbe(task, spec.live, robot, budget_s=1.0, steps=steps, warmup_steps=20)


def steps_beside(probe: Any, decode: Callable[[bytes], Any] | None, packets: list[bytes]) -> np.ndarray:
    """500 x 30 step times (ms), with ``decode`` run on every packet at 120 Hz in a thread meanwhile."""
    stop = threading.Event()

    def stream() -> None:
        k, due = 0, time.perf_counter()
        while not stop.is_set():
            due += 1.0 / STREAM_RATE_HZ
            if (wait := due - time.perf_counter()) > 0:
                time.sleep(wait)
            assert decode is not None
            decode(packets[k % len(packets)])
            k += 1

    thread = threading.Thread(target=stream, daemon=True) if decode is not None else None
    if thread is not None:
        thread.start()
    try:
        return np.asarray(probe(500, 30)) * 1000.0
    finally:
        stop.set()
        if thread is not None:
            thread.join()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=400, help="stream frames to decode")
    parser.add_argument("--repeats", type=int, default=5, help="passes over the frames per decoder")
    parser.add_argument("--steps", type=int, default=300, help="timed planner steps per condition")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()

    from manicast.data.comad import write_comad_episode

    packets, episode = stream_packets(args.frames)
    result: dict[str, Any] = {"decode_ms": time_decoders(packets, args.repeats)}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "stirring.json"
        write_comad_episode(episode, path)
        probe = planner_probe(path, args.steps)
        decoders = {"alone": None, "natnet": natnet_decoder(), "manicast": fast_decoder()}
        steps: dict[str, list[np.ndarray]] = {name: [] for name in decoders}
        for _ in range(2):
            for name, decode in decoders.items():
                steps[name].append(steps_beside(probe, decode, packets))
    result["planner_step_ms"] = {
        name: {
            "p50": float(np.median(np.concatenate(runs))),
            "p90": float(np.percentile(np.concatenate(runs), 90)),
            "p99": float(np.percentile(np.concatenate(runs), 99)),
        }
        for name, runs in steps.items()
    }
    d, s = result["decode_ms"], result["planner_step_ms"]
    result["ratios"] = {
        "decode": d["manicast"] / d["natnet"],
        "planner_p50_beside": s["manicast"]["p50"] / s["natnet"]["p50"],
        "planner_p99_beside": s["manicast"]["p99"] / s["natnet"]["p99"],
    }
    if args.json:
        print(json.dumps(result, indent=1))
        return
    print(
        f"decode one frame: natnet {d['natnet']:.3f} ms, manicast {d['manicast']:.3f} ms "
        f"(ratio {result['ratios']['decode']:.3f})"
    )
    for name, q in s.items():
        print(
            f"planner 500x30 step, decoding thread {name:8s}: p50 {q['p50']:.2f} / p90 {q['p90']:.2f} / "
            f"p99 {q['p99']:.2f} ms"
        )
    print(
        f"ratios beside the planner (manicast / natnet): p50 {result['ratios']['planner_p50_beside']:.3f}, "
        f"p99 {result['ratios']['planner_p99_beside']:.3f}"
    )


if __name__ == "__main__":
    main()
