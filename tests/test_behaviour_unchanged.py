"""A refactor changes no behaviour, on any CPU: golden numbers where deterministic, bounds where not.

Why not golden closed-loop numbers (issue 20): a closed loop is chaotic. Float32 reductions whose last
bit differs between CPUs (BLAS kernels, SIMD width, thread count) move one MPPI rollout, then the
whole trajectory; a closed-loop number at 1e-6 relative holds only on the machine that wrote it (the
previous version of this module failed on an AMD EPYC: a stirring run's cost sum 117534.58, not
132743.49). So the protection is split in two.

1. **Golden numbers of what is deterministic by construction** (``tests/golden/deterministic.json``):

   * the evaluation windows of the generated test split (counts, transition counts, float64 sums of
     the float32 positions and times): exact arithmetic on the same data, compared at 1e-12;
   * the Table-1 metrics of CUR and CVM on those windows: float32 element-wise arithmetic and
     NumPy's pairwise sums, no BLAS, no threads; compared at 1e-6 relative (about 16 float32 ulps:
     room for a reduction order that some NumPy build might dispatch per CPU; a change of a metric,
     a window or a baseline moves them by 1e-3 or more);
   * the first :data:`STEPS` MPC steps of each task from fixed start states (the task's start
     pose at rest, at two times of its first event segment, with CVM and FUT forecasts), with the
     planner in **float64** (the paper's 500 particles, the sampler unchanged: its quasi-random
     splines are float64 NumPy, its white noise ``torch.randn`` in float64), and the per-term
     costs of one fixed rollout (seeded accelerations) in the last step's scene. Per step: the
     commanded acceleration, the best cost, its split by term, the task's mode. Float64 rounding
     (2.2e-16 per operation) through a few thousand operations and :data:`STEPS` feedback steps
     stays far below the 1e-8 relative (1e-10 absolute) they are compared at. Measured on an AMD
     EPYC: ``OMP_NUM_THREADS=2`` gives the same bits as 1; ``ATEN_CPU_CAPABILITY=default`` (the
     generic kernels, other ``exp``/``sin`` code) differs from ``avx2`` by at most 4e-12 relative
     (2.4e-10 absolute on a cost of 1.2e4). A changed cost weight, noise scale, dynamics or task
     rule moves them by far more (a weight 1.0 -> 1.1 or the noise
     sigma 0.15 -> 0.16 each fail all three MPC tests).

2. **Closed-loop statistics inside measured bounds** (``tests/golden/closed_loop_bounds.json``): the
   float32 ``eval plan`` the previous version compared bit for bit (16 particles, event segments,
   CUR/CVM/FUT, MPPI seed 0) now checks per task and forecaster its pooled statistics (mean
   per-step cost, share of each task mode, stopped share) against bounds measured over four runs
   (MPPI seeds 1-3, and seed 0 under ``ATEN_CPU_CAPABILITY=default``): ``[min - m, max + m]`` with
   ``m = MARGIN x (max - min) + FLOOR x |mean|`` (see :func:`bounds`). A seed stands in for a CPU:
   a last-bit difference decorrelates a chaotic trajectory as completely as another seed does
   (seed 0's stirring cost sums moved by 13 % between two machines). The test's own run (seed 0,
   the CPU's own kernels) is not among the measured ones, so every run of it is a check on a
   trajectory the bounds were not fitted to (it passed here with the AVX2 kernels at
   ``OMP_NUM_THREADS=1``, and at ``=2`` in torch's deterministic mode; the old golden files'
   seed-0 step costs, written on another machine, lie inside too). The bounds are a coarse net
   (the mean step cost of one forecaster spreads by 5-25 % between seeds, a mode share decided by
   the arm's progress by more): they catch a behaviour that shifts the distribution (a cost that
   no longer pulls, a sampler that no longer explores); the golden MPC steps above catch every
   other change (the weight 1.0 -> 1.1 above stays inside these bounds).

Regenerating, on purpose, with the reason in the commit message:

* golden numbers: ``MANICAST_REGEN_GOLDEN=1 python -m pytest tests/test_behaviour_unchanged.py
  tests/reproduce/test_reproduce.py -k "deterministic or numbers_unchanged"``;
* bounds: ``python tests/golden/measure_closed_loop_bounds.py`` (the four runs above, about 20
  CPU-minutes; writes ``closed_loop_bounds.json`` with the measured values beside the
  bounds).

``MANICAST_TORCH_DETERMINISTIC=1`` runs any test with ``torch.use_deterministic_algorithms(True)``
(``tests/conftest.py``); both settings pass.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from manicast.cli import main
from manicast.data.synth.generate import generate_dataset

GOLDEN = Path(__file__).parent / "golden"
REGEN = os.environ.get("MANICAST_REGEN_GOLDEN") == "1"
TASKS = ("stirring", "handover", "table_setting")
#: MPC steps of each deterministic run (float64; few enough that no rounding difference grows).
STEPS = 4
#: Forecasters of the deterministic runs and of the closed-loop statistics.
FORECASTERS = ("cvm", "fut")
#: Widening of the measured range on each side, as a share of the range (see :func:`bounds`).
MARGIN = 1.5
#: Further widening on each side, as a share of the measured mean (see :func:`bounds`).
FLOOR = 0.2


def assert_close(got, want, path: str = "", rel: float = 1e-6, abs_: float = 1e-9) -> None:
    """Nested dicts/lists of numbers equal to ``rel`` relative (or ``abs_`` absolute); others exactly."""
    if isinstance(want, dict):
        assert isinstance(got, dict), f"{path}: {got!r} is not a mapping"
        assert set(got) == set(want), f"{path}: keys {sorted(got)} != {sorted(want)}"
        for key in want:
            assert_close(got[key], want[key], f"{path}.{key}", rel, abs_)
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), f"{path}: length {len(got)} != {len(want)}"
        for i, (g, w) in enumerate(zip(got, want, strict=True)):
            assert_close(g, w, f"{path}[{i}]", rel, abs_)
    elif isinstance(want, float) and not isinstance(want, bool):
        assert isinstance(got, (int, float)), f"{path}: {got!r} is not a number"
        assert math.isclose(got, want, rel_tol=rel, abs_tol=abs_), f"{path}: {got!r} != {want!r}"
    else:
        assert got == want, f"{path}: {got!r} != {want!r}"


def check_golden(name: str, values: dict, rel: float = 1e-6, abs_: float = 1e-9) -> None:
    """Compare ``values`` with ``tests/golden/<name>.json`` (or write it when regenerating)."""
    path = GOLDEN / f"{name}.json"
    values = json.loads(json.dumps(values))  # the same float/list normal form as the saved file
    if REGEN:
        path.write_text(json.dumps(values, indent=1, sort_keys=True) + "\n", encoding="utf-8")
        return
    assert path.is_file(), f"{path} is missing; see this module's docstring"
    assert_close(values, json.loads(path.read_text(encoding="utf-8")), name, rel, abs_)


@pytest.fixture(scope="module")
def quick_data(tmp_path_factory):
    data = tmp_path_factory.mktemp("golden") / "comad"
    generate_dataset(data, seed=0, quick=True)
    return data


# ----------------------------------------------------------------------- 1. deterministic golden
def window_numbers(data: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """Per task: the test windows' checksums, and CUR's and CVM's Table-1 metrics (mm) on them."""
    from manicast.forecast.baselines import ConstantVelocity, CurrentPose
    from manicast.forecast.evaluate import evaluate, load_windows
    from manicast.forecast.metrics import BootstrapConfig

    windows_out, metrics_out = {}, {}
    for task in ("handover", "reactive_stirring", "table_setting"):
        w = load_windows(data, tasks=[task])
        windows_out[task] = {
            "n": len(w),
            "transition": int(w.is_transition.sum()),
            "episodes": list(w.episode_names),
            **{
                f"{name}_sum": float(np.sum(getattr(w, name), dtype=np.float64))
                for name in ("history", "future", "origin", "time_s")
            },
            "history_abs_sum": float(np.abs(w.history).sum(dtype=np.float64)),
        }
        result = evaluate([CurrentPose(), ConstantVelocity()], w, bootstrap=BootstrapConfig(resamples=0))
        metrics_out[task] = {
            name: {m: v.mean_mm for m, v in values.items()} for name, values in result.metrics["all"].items()
        }
    return windows_out, metrics_out


def mpc_steps(data: Path, task: str, steps: int = STEPS) -> dict[str, Any]:
    """The first ``steps`` float64 MPC steps of ``task`` from fixed states, and a fixed rollout's costs.

    Start states: the task's start pose at rest, at the first event segment's start and at its
    event (``pre_s`` later), for each of :data:`FORECASTERS`.
    """
    from manicast.data.io import read_episodes
    from manicast.planner.mpc import ArmMPC
    from manicast.planner.rollout import ArmState
    from manicast.sim.clock import SimClock
    from manicast.sim.evaluate import PlanEvalConfig, segments_for
    from manicast.sim.forecasts import forecast_track, resolve_forecaster
    from manicast.sim.loop import ControlLoop, HandedForecast
    from manicast.sim.playback import Playback
    from manicast.sim.rollout import closed_loop_mpc, robot_config, start_arm
    from manicast.tasks.registry import make_task, task_spec

    spec = task_spec(task)
    episode = next(e for e in read_episodes(data) if e.task == spec.name and e.metadata["split"] == "test")
    plan = PlanEvalConfig(segments="events")
    segment = segments_for(task, episode, plan)[0]
    mpc_config = replace(closed_loop_mpc(), dtype="float64")
    clock = SimClock()
    out: dict[str, Any] = {}
    tracks: dict[tuple[str, str], Any] = {}
    for start_s in (segment[0], segment[0] + plan.pre_s):
        for name in FORECASTERS:
            task_obj, inputs = make_task(task, episode, plan.scenes, start_s, None)
            if (inputs.partner, name) not in tracks:
                playback = Playback(episode, inputs.partner)
                tracks[inputs.partner, name] = forecast_track(playback, resolve_forecaster(name))
            track = tracks[inputs.partner, name]
            robot = robot_config(task_obj.scene.robot_base, mpc_config.robot)
            arm, _ = start_arm(task_obj, robot, clock.mpc_dt)
            mpc = ArmMPC(replace(mpc_config, robot=robot), task_costs=[task_obj])
            loop = ControlLoop(task_obj, mpc, robot)
            loop.reset()
            first = int(np.ceil(start_s * clock.config.mpc_rate_hz - 1e-9))
            rows = []
            for index in range(first, first + steps):
                frame = clock.latest_frame(index)
                forecast = track.planner_input(frame)
                loop.offer(
                    HandedForecast(frame, clock.frame_time(frame), forecast, extra=track.joints[frame])
                )
                step = loop.step(clock.mpc_time(index), arm.state())
                c = step.command
                rows.append(
                    {
                        "mode": step.status.mode,
                        "status": c.status,
                        "acceleration": c.acceleration.tolist(),
                        "cost": c.cost,
                        "cost_terms": c.cost_terms,
                    }
                )
                arm.command(c.position, c.acceleration)
            # One fixed rollout in the last step's scene: every active term's cost, summed.
            rng = np.random.default_rng(0)
            actions = torch.as_tensor(
                rng.normal(0.0, 1.0, (16, mpc.controller.horizon, 7)), dtype=torch.float64
            )
            state = arm.state()
            start = ArmState(
                *(torch.as_tensor(np.asarray(v, np.float64)) for v in (state.q, state.qd, np.zeros(7)))
            )
            with torch.no_grad():
                total, _ = mpc.rollout(start, actions)
            rollout = {k: float(v.sum()) for k, v in mpc.rollout.last_terms.items()}
            rollout["total"] = float(total.sum())
            out[f"{start_s:.2f}s_{name}"] = {"steps": rows, "fixed_rollout": rollout}
    return out


def test_deterministic_windows_and_baseline_metrics(quick_data):
    windows, metrics = window_numbers(quick_data)
    check_golden("deterministic_windows", windows, rel=1e-12, abs_=1e-12)
    check_golden("deterministic_forecasting", metrics, rel=1e-6, abs_=1e-9)


@pytest.mark.parametrize("task", TASKS)
def test_deterministic_mpc_steps(task, quick_data):
    check_golden(f"deterministic_mpc_{task}", mpc_steps(quick_data, task), rel=1e-8, abs_=1e-10)


# ----------------------------------------------------------------------- 2. closed-loop statistics
def pooled_statistics(records: list[tuple[str, dict[str, np.ndarray]]]) -> dict[str, dict[str, float]]:
    """Per forecaster, pooled over its runs ``(name, arrays)``: mean step cost, mode shares, stopped share.

    ``arrays`` holds a recording's ``cost (N,)``, ``mode (N,)``, ``stopped (N,)`` and ``modes`` (the
    task's mode names, indexed by ``mode``).
    """
    pooled: dict[str, dict[str, list[np.ndarray]]] = {}
    for name, arrays in records:
        parts = pooled.setdefault(name, {"cost": [], "mode": [], "stopped": []})
        for key in parts:
            parts[key].append(np.asarray(arrays[key], np.float64))
        modes = list(arrays["modes"])
    out = {}
    for name, parts in sorted(pooled.items()):
        cost, mode, stopped = (np.concatenate(parts[k]) for k in ("cost", "mode", "stopped"))
        stats = {"mean_step_cost": float(cost.mean()), "stopped_share": float(stopped.mean())}
        stats.update({f"{m}_share": float(np.mean(mode == i)) for i, m in enumerate(modes)})
        out[name] = stats
    return out


def recording_statistics(directory: Path) -> dict[str, dict[str, float]]:
    """:func:`pooled_statistics` of the recordings ``<directory>/**/<segment>_<forecaster>.npz``."""
    records = []
    for file in sorted(directory.rglob("*.npz")):
        with np.load(file, allow_pickle=False) as rec:
            arrays = {k: rec[k] for k in ("cost", "mode", "stopped")}
            arrays["modes"] = json.loads(str(rec["meta"]))["modes"]
        records.append((file.stem.split("_", 1)[1], arrays))
    return pooled_statistics(records)


def eval_plan_args(data: Path, task: str, out: Path, seed: int = 0) -> list[str]:
    """The closed-loop run of the statistics: 16 particles, event segments, CUR, CVM and FUT."""
    args = ["eval", "plan", "--data", str(data), "--task", task, "--forecasters", ",".join(FORECASTERS)]
    args += ["--particles", "16", "--segments", "events", "--out", str(out), "--json", "--no-progress"]
    return args + ["--seed", str(seed)]


def bounds(values: list[float], margin: float = MARGIN, floor: float = FLOOR) -> tuple[float, float]:
    """``[min - m, max + m]`` with ``m = margin * (max - min) + floor * max(|mean|, 0.1)``.

    Four measured runs underestimate the spread (their range is about 2 standard deviations); with
    the margin and the floor the bounds lie about 5 standard deviations beyond the measured mean
    for a statistic spreading by 10 % of its mean, as the step costs do; the floor also keeps a
    statistic that agreed in every measured run (a mode share set by the forecast alone, or 0)
    from being pinned to one value (+-0.02 around a share of 0).
    """
    lo, hi = min(values), max(values)
    m = margin * (hi - lo) + floor * max(abs(float(np.mean(values))), 0.1)
    return lo - m, hi + m


@pytest.mark.slow
@pytest.mark.parametrize("task", TASKS)
def test_eval_plan_within_measured_bounds(task, quick_data, tmp_path, capsys):
    out = tmp_path / "plan"
    assert main(eval_plan_args(quick_data, task, out)) == 0
    json.loads(capsys.readouterr().out.strip().splitlines()[-1])  # the table is printed as JSON
    got = recording_statistics(out / "recordings")
    saved = json.loads((GOLDEN / "closed_loop_bounds.json").read_text(encoding="utf-8"))[task]
    assert set(got) == set(saved), f"{task}: forecasters {sorted(got)} != {sorted(saved)}"
    outside = []
    for name, stats in saved.items():
        assert set(got[name]) == set(stats), (
            f"{task}.{name}: statistics {sorted(got[name])} != {sorted(stats)}"
        )
        for key, entry in stats.items():
            lo, hi = entry["bounds"]
            if not lo <= got[name][key] <= hi:
                outside.append(f"{task}.{name}.{key} = {got[name][key]:.6g} outside [{lo:.6g}, {hi:.6g}]")
    assert not outside, "; ".join(outside)
