"""Compare two ``manicast reproduce`` runs: are the numbers of the second those of the first?

Usage::

    python tests/reproduce/compare_results.py BASE_RUN NEW_RUN [--allow-new-keys rerun]

The rules are those of the portable tests (``tests/reproduce/test_reproduce.py::test_numbers_unchanged``
and ``tests/test_behaviour_unchanged.py``), applied to two runs on the same machine:

* structure: results.json's nested keys and lengths are the same (keys listed in
  ``--allow-new-keys`` may be new in NEW_RUN: intended additions);
* deterministic by construction (the data counts, the members, CUR/CVM/FUT's forecasting): equal at
  1e-6 relative;
* trained models (forecasting, its intervals, seed means, paired differences): within
  :data:`LEARNED_TOLERANCE_MM` mm;
* closed loops: the planning cells are compared exactly (counted), and the closed-loop statistics
  of CUR, CVM and FUT's recordings (:func:`test_behaviour_unchanged.recording_statistics`) must
  differ by no more than the width of their bounds in ``tests/golden/closed_loop_bounds.json``;
* the observations' and the checks' verdicts (``holds``) and the checks' names are the same.

Prints one line per rule and exits 1 if any fails.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # tests/: test_behaviour_unchanged

from test_behaviour_unchanged import GOLDEN, recording_statistics  # noqa: E402

#: Allowed difference of a trained model's metric, mm (as test_reproduce.LEARNED_TOLERANCE_MM).
LEARNED_TOLERANCE_MM = 0.05
#: Forecasters without training.
BASELINES = ("cur", "cvm", "fut")
#: Data task name -> the task name of closed_loop_bounds.json.
BOUNDS_TASK = {"reactive_stirring": "stirring", "handover": "handover", "table_setting": "table_setting"}


def shape(value: Any, allowed: frozenset[str] = frozenset()) -> Any:
    """Nested keys and lengths; every number (and None) alike; ``allowed`` top-level keys dropped."""
    if isinstance(value, dict):
        return {k: shape(v) for k, v in value.items() if k not in allowed}
    if isinstance(value, list):
        return [shape(v) for v in value]
    if value is None or (isinstance(value, int | float) and not isinstance(value, bool)):
        return "number"
    return type(value).__name__


def numbers(value: Any, path: str = "") -> dict[str, float]:
    """Every number of nested data by its dotted path."""
    out: dict[str, float] = {}
    if isinstance(value, dict):
        for k, v in value.items():
            out.update(numbers(v, f"{path}.{k}"))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            out.update(numbers(v, f"{path}[{i}]"))
    elif isinstance(value, int | float) and not isinstance(value, bool):
        out[path] = float(value)
    return out


def compare_numbers(
    got: Any, want: Any, rel: float = 0.0, abs_: float = 0.0
) -> tuple[int, int, float, list[str]]:
    """``(compared, equal, largest |difference|, paths outside the tolerance)``."""
    g, w = numbers(got), numbers(want)
    bad, equal, worst = [], 0, 0.0
    for key, b in w.items():
        a = g.get(key)
        if a is None:
            bad.append(f"{key}: missing")
            continue
        if (math.isnan(a) and math.isnan(b)) or a == b:
            equal += 1
            continue
        diff = abs(a - b)
        worst = max(worst, diff) if not math.isnan(diff) else math.inf
        if not math.isclose(a, b, rel_tol=rel, abs_tol=abs_):
            bad.append(f"{key}: {a!r} != {b!r}")
    return len(w), equal, worst, bad


def split(section: dict, learned: bool) -> dict:
    """``section[task][model]`` restricted to the baselines or to the trained models."""
    return {t: {m: v for m, v in ms.items() if (m not in BASELINES) == learned} for t, ms in section.items()}


def closed_loop_lines(base: Path, new: Path) -> tuple[list[str], bool]:
    """The closed-loop statistics of both runs' recordings against the bounds' widths."""
    saved = json.loads((GOLDEN / "closed_loop_bounds.json").read_text(encoding="utf-8"))
    lines, ok = [], True
    for task, name in BOUNDS_TASK.items():
        a = recording_statistics(base / "plan" / task / "recordings")
        b = recording_statistics(new / "plan" / task / "recordings")
        if set(a) != set(b):
            lines.append(f"closed loop {task}: forecasters {sorted(a)} != {sorted(b)}")
            ok = False
            continue
        worst, outside, count = 0.0, [], 0
        for model, stats in saved[name].items():
            for key, entry in stats.items():
                lo, hi = entry["bounds"]
                d = abs(b[model][key] - a[model][key])
                count += 1
                worst = max(worst, d / (hi - lo))
                if d > hi - lo:
                    outside.append(f"{model}.{key}")
        ok = ok and not outside
        lines.append(
            f"closed loop {task}: {count} statistics of {', '.join(saved[name])}; largest difference "
            f"{100 * worst:.1f} % of its bound's width; outside: {outside or 'none'}"
        )
    return lines, ok


def main(argv: list[str] | None = None) -> int:
    """Compare the runs; print the verdicts; 0 when every rule holds."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("base", type=Path)
    parser.add_argument("new", type=Path)
    parser.add_argument("--allow-new-keys", nargs="*", default=["rerun"])
    args = parser.parse_args(argv)
    want = json.loads((args.base / "results.json").read_text(encoding="utf-8"))
    got = json.loads((args.new / "results.json").read_text(encoding="utf-8"))
    allowed = frozenset(args.allow_new_keys)
    rules: list[tuple[str, bool, str]] = []
    new_keys = sorted(set(got) - set(want))
    same = shape(got, allowed) == shape(want) and not set(new_keys) - allowed
    rules.append(
        ("structure", same, f"new top-level keys {new_keys}; missing {sorted(set(want) - set(got))}")
    )
    for key in ("counts", "members", "seeds"):
        n, eq, worst, bad = compare_numbers(got[key], want[key], 1e-6, 1e-9)
        rules.append((key, not bad, f"{eq}/{n} equal, largest difference {worst:.3g}"))
    for key in ("forecasting", "forecasting_ci95"):
        n, eq, worst, bad = compare_numbers(split(got[key], False), split(want[key], False), 1e-6, 1e-9)
        rules.append(
            (f"{key} (CUR, CVM, FUT)", not bad, f"{eq}/{n} equal, largest difference {worst:.3g} mm")
        )
        n, eq, worst, bad = compare_numbers(
            split(got[key], True), split(want[key], True), 0, LEARNED_TOLERANCE_MM
        )
        rules.append((f"{key} (trained)", not bad, f"{eq}/{n} equal, largest difference {worst:.3g} mm"))
    for key in ("seed_means", "paired"):
        n, eq, worst, bad = compare_numbers(got[key], want[key], 0, LEARNED_TOLERANCE_MM)
        rules.append((key, not bad, f"{eq}/{n} equal, largest difference {worst:.3g} mm"))
    n, eq, worst, bad = compare_numbers(got["planning"], want["planning"])
    rules.append(("planning cells (reported)", True, f"{eq}/{n} equal, largest difference {worst:.3g}"))
    lines, ok = closed_loop_lines(args.base, args.new)
    rules.append(("closed-loop statistics within the bounds' widths", ok, " | ".join(lines)))
    verdicts = {k: v["holds"] for k, v in got["observations"].items()}
    rules.append(
        (
            "observations' verdicts",
            verdicts == {k: v["holds"] for k, v in want["observations"].items()},
            str(verdicts),
        )
    )
    checks = [(c["check"], c["holds"]) for c in got["checks"]]
    rules.append(
        ("checks (names, verdicts)", checks == [(c["check"], c["holds"]) for c in want["checks"]], "")
    )
    rules.append(
        ("timing stages", list(got["timings_s"]) == list(want["timings_s"]), str(list(got["timings_s"])))
    )
    for name, passed, text in rules:
        print(f"{'ok  ' if passed else 'FAIL'} {name}: {text}")
    return 0 if all(p for _, p, _ in rules) else 1


if __name__ == "__main__":
    raise SystemExit(main())
