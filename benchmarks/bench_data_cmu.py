"""Time the CMU ASF/AMC reader against a per-line, per-frame baseline; print motion statistics.

Usage:
    python benchmarks/bench_data_cmu.py [--cmu ../shared/data/cmu_mocap/asfamc] [--trial 01/01_06]

The baseline, written here in the plain style (split each line, then a Python loop over frames and
bones with one 3x3 product each), also cross-checks the library's positions. The statistics are
wrist speeds of every trial of the timed trial's subject, both wrists pooled: finite differences at
the capture rate (120 Hz) and over every 5th frame (24 Hz, close to the 25 Hz model rate).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from manicast.data.cmu import CMU_LENGTH_TO_METRES, parse_asf, read_cmu_directory, read_cmu_trial
from manicast.data.rotations import axis_rotation

DEFAULT_CMU = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "cmu_mocap" / "asfamc"


def _euler_applied_in_order(angles_deg, axes: str) -> np.ndarray:
    m = np.eye(3)
    for angle, axis in zip(angles_deg, axes, strict=True):
        m = axis_rotation(axis, np.radians(angle)) @ m
    return m


def baseline_read(asf_path: Path, amc_path: Path) -> dict[str, np.ndarray]:
    """Per-line parse and per-frame, per-bone forward kinematics; bone ends in metres, y up."""
    skeleton = parse_asf(asf_path)
    frames: list[dict[str, list[float]]] = []
    for line in amc_path.read_text().splitlines():
        tokens = line.split()
        if not tokens or tokens[0].startswith((":", "#")):
            continue
        if len(tokens) == 1 and tokens[0].isdigit():
            frames.append({})
        else:
            frames[-1][tokens[0]] = [float(t) for t in tokens[1:]]
    ends = {name: np.empty((len(frames), 3)) for name in ("root", *skeleton.bones)}
    for f, frame in enumerate(frames):
        root = frame["root"]
        world = {"root": _euler_applied_in_order(root[3:6], "xyz")}
        ends["root"][f] = np.array(root[:3]) * CMU_LENGTH_TO_METRES
        for bone in skeleton.bones.values():
            c = _euler_applied_in_order(np.degrees(bone.axis_rad), bone.axis_order.lower())
            m = _euler_applied_in_order(frame.get(bone.name, []), "".join(d[1] for d in bone.dof))
            world[bone.name] = world[bone.parent] @ c @ m @ c.T
            offset = bone.direction * bone.length * CMU_LENGTH_TO_METRES
            ends[bone.name][f] = ends[bone.parent][f] + world[bone.name] @ offset
    return ends


def _best_of(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cmu", type=Path, default=DEFAULT_CMU, help="the asfamc directory")
    parser.add_argument("--trial", default="01/01_06", help="trial to time, SUBJECT/TRIAL")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    subject = args.trial.split("/")[0]
    asf, amc = args.cmu / subject / f"{subject}.asf", args.cmu / f"{args.trial}.amc"

    episode = read_cmu_trial(asf, amc)
    fast = _best_of(lambda: read_cmu_trial(asf, amc), args.repeats)
    base = _best_of(lambda: baseline_read(asf, amc), 1)
    ref = baseline_read(asf, amc)
    ref_wrist = ref["lradius"] @ np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]])  # (x, y, z) -> (x, -z, y)
    err = np.abs(episode.joints("subject", ("LWristOut",))[0][:, 0] - ref_wrist).max()
    print(f"trial {args.trial}: {episode.num_frames} frames, {amc.stat().st_size / 1e6:.1f} MB")
    print(f"read_cmu_trial  {fast * 1e3:8.1f} ms  (best of {args.repeats})")
    print(f"baseline        {base * 1e3:8.1f} ms  (per-line parse + per-frame FK loop)")
    print(f"speed-up        {base / fast:8.1f} x   max |wrist - baseline wrist| = {err:.2e} m")

    episodes = read_cmu_directory(args.cmu / subject)
    speeds = {120: [], 24: []}
    for ep in episodes:
        wrists = ep.joints("subject", ("LWristOut", "RWristOut"))[0].astype(np.float64)
        for rate, stride in ((120, 1), (24, 5)):
            step = wrists[::stride]
            speeds[rate].append(
                (np.linalg.norm(np.diff(step, axis=0), axis=-1) * ep.rate_hz / stride).ravel()
            )
    frames = sum(e.num_frames for e in episodes)
    print(
        f"subject {subject}: {len(episodes)} trials, {frames} frames, {frames / 120 / 60:.1f} min at 120 Hz"
    )
    for rate, chunks in speeds.items():
        v = np.concatenate(chunks)
        p50, p95, p99 = np.percentile(v, [50, 95, 99])
        print(
            f"wrist speed at {rate:3d} Hz: p50 {p50:.3f}  p95 {p95:.3f}  p99 {p99:.3f}  max {v.max():.2f} m/s"
        )


if __name__ == "__main__":
    main()
