"""``manicast data generate``, ``data generate-corpus`` and ``data compare``: the embedded default data.

* ``data generate --out DIR [--seed N] [--quick] [--force]`` writes the generated two-person dataset in
  the CoMaD release layout (19 stirring, 27 handover, 15 table-setting episodes; ``--quick``: 4 short
  ones each).
* ``data generate-corpus --out DIR --hours H [--seed N] [--force]`` writes single-person motion for
  pre-training.

Both record what they wrote in ``DIR/.manicast-manifest`` and only ever replace those files; a
directory with other files is refused unless ``--force`` (which still never deletes or overwrites them).
* ``data compare A B [--json] [--task T] [--transitions-only]`` prints realism statistics of two datasets
  (any supported format) side by side, then their forecastability statistics (onset AUC, trunk and
  shoulder lead, still-history share, CUR/CVM error at 1 s) for all episodes and per task, then their
  persistence of motion per regime (locomotion / in place) and in-place wrist speeds, strokes and
  reversals (:func:`~manicast.data.synth.forecastability.persistence_statistics`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from manicast.data.io import read_episodes
from manicast.data.synth.forecastability import (
    PoseForecaster,
    forecastability_statistics,
    format_groups,
    persistence_statistics,
)
from manicast.data.synth.generate import generate_corpus, generate_dataset
from manicast.data.synth.realism import compare_table, format_table, realism_statistics, transition_segments


def register(groups: dict[str, argparse._SubParsersAction]) -> None:
    """Add ``data generate``, ``data generate-corpus`` and ``data compare`` to the ``data`` group."""
    data = groups["data"]
    gen = data.add_parser(
        "generate",
        help="write the generated two-person dataset (CoMaD format and layout)",
        description="Generate two-person collaborative episodes (reactive stirring, handover, table setting) "
        "in the CoMaD format and the release's layout.",
    )
    gen.add_argument("--out", type=Path, required=True, help="output directory")
    gen.add_argument("--seed", type=int, default=0, help="dataset seed (default 0)")
    gen.add_argument("--quick", action="store_true", help="4 short episodes per task (tests, quick profile)")
    gen.add_argument(
        "--force",
        action="store_true",
        help="write into a directory that holds other files (they are never deleted or overwritten)",
    )
    gen.set_defaults(handler=run_generate)

    corpus = data.add_parser(
        "generate-corpus",
        help="write single-person upper-body motion for pre-training (the role of AMASS)",
        description="Generate single-person upper-body motion at 120 Hz as one-person CoMaD-format episodes.",
    )
    corpus.add_argument("--out", type=Path, required=True, help="output directory")
    corpus.add_argument("--hours", type=float, required=True, help="hours of motion to generate")
    corpus.add_argument("--seed", type=int, default=0, help="corpus seed (default 0)")
    corpus.add_argument(
        "--force",
        action="store_true",
        help="write into a directory that holds other files (they are never deleted or overwritten)",
    )
    corpus.set_defaults(handler=run_generate_corpus)

    cmp = data.add_parser(
        "compare",
        help="realism statistics of two datasets side by side",
        description="Wrist speed and acceleration percentiles (world and body frame), peak speed per reach, "
        "path curvature, bone lengths and near-stationary frames of two datasets; then forecastability "
        "statistics (onset AUC, trunk/shoulder lead before wrist onset, still-history share, CUR and CVM "
        "error at 1 s) for all episodes and per task.",
    )
    cmp.add_argument("a", type=Path, help="first dataset (any supported format)")
    cmp.add_argument("b", type=Path, help="second dataset (any supported format)")
    cmp.add_argument("--json", action="store_true", help="print one JSON object")
    cmp.add_argument(
        "--task", default=None, help="only episodes of this task (datasets without tasks are kept whole)"
    )
    cmp.add_argument(
        "--transitions-only",
        action="store_true",
        help="only the annotated transition windows of each episode",
    )
    cmp.set_defaults(handler=run_compare)


def run_generate(args: argparse.Namespace) -> int:
    """Handler of ``data generate``."""
    summary = generate_dataset(
        args.out, seed=args.seed, quick=args.quick, progress=sys.stderr.isatty(), force=args.force
    )
    print(
        f"wrote {len(summary['episodes'])} episodes to {args.out} "
        f"(generated in {summary['generate_s']:.1f} s, written in {summary['write_s']:.1f} s)"
    )
    columns = ("episodes", "duration s", "windows/ep", "window s", "transition")
    print(f"{'task':<20} " + " ".join(f"{c:>11}" for c in columns))
    for task, st in summary["tasks"].items():
        print(
            f"{task:<20} {st['episodes']:>11d} {st['duration_mean_s']:>11.1f} "
            f"{st['windows_per_episode']:>11.2f} {st['window_mean_s']:>11.2f} "
            f"{100 * st['transition_fraction']:>10.1f}%"
        )
    return 0


def run_generate_corpus(args: argparse.Namespace) -> int:
    """Handler of ``data generate-corpus``."""
    summary = generate_corpus(
        args.out, hours=args.hours, seed=args.seed, progress=sys.stderr.isatty(), force=args.force
    )
    print(
        f"wrote {summary['episodes']} corpus episodes ({summary['hours']:g} h) to {args.out} in "
        f"{summary['total_s']:.1f} s (splits {summary['splits']})"
    )
    return 0


def _load(path: Path, task: str | None, transitions_only: bool) -> list:
    episodes = read_episodes(path, progress=sys.stderr.isatty())
    if task is not None and any(ep.task for ep in episodes):  # datasets without tasks stay whole
        episodes = [ep for ep in episodes if ep.task == task]
        if not episodes:
            raise ValueError(f"{path}: task: no episodes of this task (got {task!r})")
    if transitions_only and any(ep.transitions for ep in episodes):  # unannotated clips stay whole
        episodes = transition_segments(episodes)
    return episodes


def run_compare(args: argparse.Namespace) -> int:
    """Handler of ``data compare``."""
    names = (args.a.name or str(args.a), args.b.name or str(args.b))
    if names[0] == names[1]:
        names = (f"A:{names[0]}", f"B:{names[1]}")
    episodes_a = _load(args.a, args.task, args.transitions_only)
    episodes_b = _load(args.b, args.task, args.transitions_only)
    rows = compare_table(realism_statistics(episodes_a), realism_statistics(episodes_b), names)
    from manicast.data.windows import WindowConfig
    from manicast.forecast.baselines import ConstantVelocity, CurrentPose

    horizon = WindowConfig().horizon
    baselines: dict[str, PoseForecaster] = {"cur": CurrentPose(horizon), "cvm": ConstantVelocity(horizon)}
    forecastability = {
        names[0]: forecastability_statistics(episodes_a, baselines=baselines),
        names[1]: forecastability_statistics(episodes_b, baselines=baselines),
    }
    persistence = {names[0]: persistence_statistics(episodes_a), names[1]: persistence_statistics(episodes_b)}
    if args.json:

        def clean(v: object) -> object:
            return None if isinstance(v, float) and not math.isfinite(v) else v

        out = {
            "a": str(args.a),
            "b": str(args.b),
            "names": list(names),
            "rows": [{k: clean(v) for k, v in r.items()} for r in rows],
            "forecastability": {
                name: {g: {k: clean(v) for k, v in st.values.items()} for g, st in groups.items()}
                for name, groups in forecastability.items()
            },
            "persistence": {
                name: {k: clean(v) for k, v in st.values.items()} for name, st in persistence.items()
            },
        }
        print(json.dumps(out, indent=2))
    else:
        print(format_table(rows, names))
        print()
        columns = {f"{name}:{g}": st for name, groups in forecastability.items() for g, st in groups.items()}
        print(format_groups(columns))
        print()
        print(format_groups(persistence))
    return 0
