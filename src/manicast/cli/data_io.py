"""``manicast data info PATH``: what a motion file or directory holds.

Prints persons, frames, duration, rate, joints, missing share, annotated transition windows
(count, seconds, share of frames) and the forecasting windows available at 25 Hz, for one
episode or for each episode of a directory with a total row, and for BVH how each file was read (its
joint-naming convention, length unit and up axis, detected or given: ``--joint-map``,
``--length-unit``, ``--up-axis``); ``--json`` prints the same numbers as one JSON object
(:meth:`manicast.data.summary.DataSummary.to_dict`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from manicast.cli.data_options import add_read_options, read_options
from manicast.data.io import FORMATS, detect_format, read_episodes
from manicast.data.summary import DataSummary, EpisodeSummary, summarize


def register(groups: dict[str, argparse._SubParsersAction]) -> None:
    """Add ``data info`` to the ``data`` group."""
    parser = groups["data"].add_parser(
        "info",
        help="summarise a motion file or directory (CoMaD, CMU, BVH, AMASS, OptiTrack, C3D, Motive CSV)",
        description=__doc__.splitlines()[0],
    )
    parser.add_argument("path", type=Path, help="a motion file or directory")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--format", choices=sorted(FORMATS), help="force the format (default: detect)")
    add_read_options(parser)
    parser.set_defaults(handler=run_info)


def run_info(args: argparse.Namespace) -> int:
    """Handler of ``data info``."""
    fmt = args.format or detect_format(args.path)
    episodes = read_episodes(
        args.path, format=fmt, progress=not args.json and sys.stderr.isatty(), **read_options(args)
    )
    summary = summarize(episodes, path=str(args.path), format=fmt)
    if args.json:
        print(json.dumps(summary.to_dict(), indent=2))
    elif len(summary.episodes) == 1:
        print(format_episode(summary.episodes[0], fmt))
    else:
        print(format_table(summary))
    return 0


def _pct(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f} %"


def _int(value: int | None) -> str:
    return "-" if value is None else str(value)


def format_episode(row: EpisodeSummary, fmt: str | None) -> str:
    """Human-readable block for one episode."""
    reaching = f" (reaching: {row.reaching_person})" if row.reaching_person else ""
    lines = [
        f"{row.name}  ({fmt}: {row.source})",
        f"  task / split        {row.task or '-'} / {row.split or '-'}",
        f"  persons             {', '.join(row.persons)}{reaching}",
        f"  objects             {', '.join(row.objects) or '-'}",
        f"  frames              {row.frames} ({row.duration_s:.2f} s at {row.rate_hz:g} Hz)",
        f"  joints              {row.joints}",
        f"  missing             {_pct(row.missing_percent)}"
        f" (window joints {_pct(row.window_joints_missing_percent)})",
        f"  transition windows  {row.transition_windows}, {row.transition_s:.2f} s, "
        f"{_pct(row.transition_frames_percent)} of frames"
        + (" (whole episode)" if row.all_transition else ""),
        f"  windows at {row.model_rate_hz:g} Hz    {_int(row.windows)} (transition "
        f"{_int(row.transition_model_windows)}, dropped for missing data {_int(row.dropped_missing)})",
    ]
    if row.reading is not None:
        lines.append(f"  read as             {describe_reading(row.reading)}")
    return "\n".join(lines)


def describe_reading(reading: dict) -> str:
    """``bandai joint names (detected), cm (detected: arm 0.466 m), y up (detected)``."""
    detected = set(reading.get("detected", ()))

    def how(key: str, extra: str = "") -> str:
        return f" (detected{extra})" if key in detected else " (given)"

    arm = reading.get("arm_length_m")
    if isinstance(arm, list):
        arm = f": arm {arm[0]:.3f} m" if arm[0] == arm[1] else f": arm {arm[0]:.3f}-{arm[1]:.3f} m"
    else:
        arm = "" if arm is None else f": arm {arm:.3f} m"
    return (
        f"{reading['convention']} joint names{how('convention')}, {reading['length_unit']}"
        f"{how('length_unit', arm)}, {reading['up_axis']} up{how('up_axis')}"
    )


_COLUMNS = (
    ("episode", "<"),
    ("task", "<"),
    ("split", "<"),
    ("persons", ">"),
    ("frames", ">"),
    ("seconds", ">"),
    ("Hz", ">"),
    ("joints", ">"),
    ("missing", ">"),
    ("trans", ">"),
    ("trans s", ">"),
    ("trans %", ">"),
    ("windows", ">"),
    ("trans win", ">"),
    ("dropped", ">"),
)


def format_table(summary: DataSummary) -> str:
    """One row per episode and a total row."""
    rows = [
        [
            r.name,
            r.task or "-",
            r.split or "-",
            str(len(r.persons)),
            str(r.frames),
            f"{r.duration_s:.1f}",
            f"{r.rate_hz:g}",
            str(r.joints),
            _pct(r.missing_percent),
            str(r.transition_windows),
            f"{r.transition_s:.1f}",
            _pct(r.transition_frames_percent),
            _int(r.windows),
            _int(r.transition_model_windows),
            _int(r.dropped_missing),
        ]
        for r in summary.episodes
    ]
    t = summary.total
    rows.append(
        [
            f"total ({t['episodes']})",
            "",
            "",
            str(len(t["persons"])),
            str(t["frames"]),
            f"{t['duration_s']:.1f}",
            ",".join(f"{r:g}" for r in t["rate_hz"]),
            "",
            _pct(t["missing_percent"]),
            str(t["transition_windows"]),
            f"{t['transition_s']:.1f}",
            _pct(t["transition_frames_percent"]),
            _int(t["windows"]),
            _int(t["transition_model_windows"]),
            _int(t["dropped_missing"]),
        ]
    )
    header = [name for name, _ in _COLUMNS]
    widths = [max(len(row[i]) for row in [header, *rows]) for i in range(len(header))]

    def line(cells: list[str]) -> str:
        return "  ".join(f"{c:{align}{w}}" for c, (_, align), w in zip(cells, _COLUMNS, widths, strict=True))

    title = f"{summary.path} ({summary.format}, {len(summary.episodes)} episodes)"
    readings = [f"read as: {describe_reading(r)}: {r['episodes']} episode(s)" for r in t.get("readings", [])]
    return "\n".join(
        [
            title,
            line(header),
            *(line(r) for r in rows[:-1]),
            line(["-" * w for w in widths]),
            line(rows[-1]),
            *readings,
        ]
    )
