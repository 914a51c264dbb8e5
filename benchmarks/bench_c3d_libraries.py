"""Benchmark: the two maintained C3D libraries on PyPI, ``ezc3d`` and ``c3d``, read side by side.

Usage::

    python benchmarks/bench_c3d_libraries.py [--json] [--repeats 3] [--markers 100] [--frames 60000]
        [--samples DIR]

Measures, in this one process:

* speed: the wall and process CPU time (medians of ``--repeats``, the two libraries interleaved) to
  read every marker position and residual of a
  large file (``--markers`` x ``--frames``, float format, written once with ``ezc3d``) into one
  ``(frames, markers, 3)`` array, with each library;
* correctness: on every ``.c3d`` under ``--samples`` (real files; default: the project's fixture
  directory) and on an integer-format file written by ``c3d`` (``POINT:SCALE > 0``, the other
  storage variant of the format), whether both libraries agree on the labels, the rate, the first
  frame, which samples are gaps (negative residual) and the positions of all others (largest
  difference, in file units); with ``--nexus C3D CSV``, each library's largest difference from
  Vicon Nexus's own CSV export of the same trial (an authority independent of both).

Both libraries are optional dependencies of this script only; it says which is missing.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

DEFAULT_SAMPLES = Path(__file__).resolve().parents[1] / "tests" / "data" / "samples"


def read_ezc3d(path: Path) -> dict[str, Any]:
    """Positions ``(F, M, 3)``, gap mask ``(F, M)``, labels, rate and first frame, with ezc3d."""
    import ezc3d

    c = ezc3d.c3d(str(path))
    points = c["data"]["points"]  # (4, M, F)
    residuals = c["data"]["meta_points"]["residuals"][0]  # (M, F)
    return {
        "positions": np.transpose(points[:3], (2, 1, 0)),
        "gaps": residuals.T < 0,
        "labels": [s.strip() for s in c["parameters"]["POINT"]["LABELS"]["value"]],
        "rate": float(c["header"]["points"]["frame_rate"]),
        "first_frame": int(c["header"]["points"]["first_frame"]),
    }


def read_c3d(path: Path) -> dict[str, Any]:
    """The same, with the ``c3d`` package (frame by frame, as its reader yields them)."""
    import c3d

    with path.open("rb") as fh:
        reader = c3d.Reader(fh)
        frames = [points for _, points, _ in reader.read_frames(copy=True)]
        table = np.stack(frames)  # (F, M, 5): x, y, z, residual, camera mask
        return {
            "positions": table[:, :, :3],
            "gaps": table[:, :, 3] < 0,
            "labels": [s.strip() for s in reader.point_labels],
            "rate": float(reader.point_rate),
            "first_frame": int(reader.first_frame),
        }


def write_large(path: Path, markers: int, frames: int, seed: int = 0) -> None:
    """A float-format C3D of random-walk markers in mm at 120 Hz, 1 % of samples gaps."""
    import ezc3d

    rng = np.random.default_rng(seed)
    pos = np.cumsum(rng.normal(0.0, 1.0, (3, markers, frames)), axis=2) + 1000.0
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [120.0]
    c["parameters"]["POINT"]["LABELS"]["value"] = [f"M{i:03d}" for i in range(markers)]
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    points = np.ones((4, markers, frames))
    points[:3] = pos
    gaps = rng.random((markers, frames)) < 0.01
    points[:3, gaps] = np.nan
    c["data"]["points"] = points
    residuals = np.zeros((1, markers, frames))
    residuals[0, gaps] = -1.0
    c["data"]["meta_points"]["residuals"] = residuals
    c.write(str(path))


def write_integer(path: Path, template: dict[str, Any]) -> None:
    """An integer-format C3D (``POINT:SCALE`` 0.1 mm) of the first 200 frames of ``template``."""
    import c3d

    pos = np.nan_to_num(template["positions"][:200])
    gaps = template["gaps"][:200]
    writer = c3d.Writer(point_rate=template["rate"], point_scale=0.1)
    writer.set_point_labels(template["labels"])
    for f in range(pos.shape[0]):
        table = np.zeros((pos.shape[1], 5), dtype=np.float32)
        table[:, :3] = pos[f]
        table[:, 3] = np.where(gaps[f], -1.0, 0.0)
        writer.add_frames([(table, np.zeros((0, 0)))])
    with path.open("wb") as fh:
        writer.write(fh)


def compare(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    """Agreement of two reads of one file."""
    same_shape = a["positions"].shape == b["positions"].shape
    gaps_equal = same_shape and bool(np.array_equal(a["gaps"], b["gaps"]))
    diff = None
    if gaps_equal:
        seen = ~a["gaps"]
        diff = float(np.max(np.abs(a["positions"][seen] - b["positions"][seen]), initial=0.0))
    return {
        "shape": list(a["positions"].shape),
        "shape_equal": same_shape,
        "labels_equal": a["labels"] == b["labels"],
        "rate": [a["rate"], b["rate"]],
        "first_frame": [a["first_frame"], b["first_frame"]],
        "gaps_equal": gaps_equal,
        "gap_share": float(a["gaps"].mean()),
        "max_position_diff": diff,
    }


def read_nexus_trajectories(path: Path) -> tuple[list[str], np.ndarray]:
    """Labels and ``(F, M, 3)`` positions (NaN: empty cell) of a Vicon Nexus CSV export's
    ``Trajectories`` section (``name,,,`` row, ``Field #,X,Y,Z`` row, then one row per frame)."""
    lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    start = next(i for i, line in enumerate(lines) if line.strip().upper() == "TRAJECTORIES")
    labels = [n for n in lines[start + 2].split(",")[1:] if n]
    rows = []
    for line in lines[start + 4 :]:
        cells = line.split(",")
        if not cells[0].strip().isdigit():
            break
        values = [float(c) if c.strip() else np.nan for c in cells[1 : 1 + 3 * len(labels)]]
        rows.append(values + [np.nan] * (3 * len(labels) - len(values)))
    return [label.split(":")[-1] for label in labels], np.array(rows).reshape(len(rows), len(labels), 3)


def compare_to_nexus(c3d_path: Path, csv_path: Path) -> dict[str, float]:
    """Largest difference (file units) of each library's read of ``c3d_path`` from Vicon Nexus's own
    CSV export of the same trial (the CSV prints about 7 significant digits)."""
    labels, reference = read_nexus_trajectories(csv_path)
    out = {}
    for name, fn in (("ezc3d", read_ezc3d), ("c3d", read_c3d)):
        read = fn(c3d_path)
        positions = read["positions"][:, [read["labels"].index(label) for label in labels]]
        out[f"{name}_max_abs_diff"] = float(np.nanmax(np.abs(positions - reference)))
    return out


def timed(fn: Any, path: Path, repeats: int) -> tuple[float, float]:
    """Median wall and process CPU seconds of ``fn(path)`` (CPU time is what a shared machine
    disturbs least; both are reported)."""
    wall, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        fn(path)
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return statistics.median(wall), statistics.median(cpu)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its table (or JSON)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--markers", type=int, default=100)
    parser.add_argument("--frames", type=int, default=60000)
    parser.add_argument("--samples", type=Path, default=DEFAULT_SAMPLES)
    parser.add_argument(
        "--nexus",
        type=Path,
        nargs=2,
        metavar=("C3D", "CSV"),
        help="a C3D file and Vicon Nexus's CSV export of the same trial (pyCGM's Sample_Static)",
    )
    args = parser.parse_args(argv)
    for module in ("ezc3d", "c3d"):
        try:
            __import__(module)
        except ImportError:
            print(f"bench_c3d_libraries: {module} is not installed (pip install {module})", file=sys.stderr)
            return 2
    result: dict[str, Any] = {"correctness": {}}
    with tempfile.TemporaryDirectory() as tmp:
        large = Path(tmp) / "large.c3d"
        write_large(large, args.markers, args.frames)
        result["large_file"] = {
            "markers": args.markers,
            "frames": args.frames,
            "mb": round(large.stat().st_size / 1e6, 1),
        }
        for _ in range(args.repeats):  # interleaved, so both see the same load
            for name, fn in (("ezc3d", read_ezc3d), ("c3d", read_c3d)):
                wall, cpu = timed(fn, large, 1)
                result["large_file"].setdefault(f"{name}_wall_s", []).append(wall)
                result["large_file"].setdefault(f"{name}_cpu_s", []).append(cpu)
        for key in [k for k in result["large_file"] if k.endswith("_s")]:
            result["large_file"][key] = statistics.median(result["large_file"][key])
        result["correctness"]["large.c3d (float, ezc3d-written)"] = compare(
            read_ezc3d(large), read_c3d(large)
        )
        samples = sorted(args.samples.glob("*.c3d")) if args.samples.is_dir() else []
        for sample in samples:
            result["correctness"][sample.name] = compare(read_ezc3d(sample), read_c3d(sample))
        if samples:
            integer = Path(tmp) / "integer.c3d"
            write_integer(integer, read_ezc3d(samples[0]))
            result["correctness"][f"integer.c3d (c3d-written from {samples[0].name})"] = compare(
                read_ezc3d(integer), read_c3d(integer)
            )
    if args.nexus:
        result["against_nexus_csv"] = {args.nexus[0].name: compare_to_nexus(*args.nexus)}
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print_table(result, args.repeats)
    return 0


def print_table(result: dict[str, Any], repeats: int) -> None:
    """The human-readable form of ``result``."""
    lf = result["large_file"]
    print(f"large file: {lf['markers']} markers x {lf['frames']} frames, {lf['mb']} MB")
    for name in ("ezc3d", "c3d"):
        wall, cpu = lf[name + "_wall_s"], lf[name + "_cpu_s"]
        print(f"  {name:6s} wall {wall:.2f} s  cpu {cpu:.2f} s  (median of {repeats})")
    for name, row in result["correctness"].items():
        print(f"{name}: {json.dumps(row)}")
    for name, row in result.get("against_nexus_csv", {}).items():
        print(f"{name} against Vicon Nexus's CSV export: {json.dumps(row)}")


if __name__ == "__main__":
    sys.exit(main())
