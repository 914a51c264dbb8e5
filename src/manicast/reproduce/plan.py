"""Stage 4, plan: closed loops of the baselines and the family on the test episodes of every registered task.

Writes ``OUT/plan/<task>/`` (``table.md``, ``table.csv``, ``results.json`` and the closed-loop
recordings under ``recordings/``) and ``OUT/plan/tables.pkl`` (the planning tables the report and
the risk stage read); its record is ``OUT/stages/plan.json``
(:class:`~manicast.reproduce.records.PlanOutput`). The tasks are those of
:data:`manicast.tasks.registry.TASK_SPECS`, in its order; a task plays the test recordings of its
``TaskSpec.recordings`` (default: its own name).
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any

from manicast.reproduce.profile import BASELINES, FAMILY, ReproduceProfile
from manicast.reproduce.records import PlanOutput, RunInputs, dump_object, load_object
from manicast.sim.evaluate import PlanEvalConfig, planning_table, run_planning
from manicast.sim.recording import Recording
from manicast.tasks.metrics.table import PlanningTable

logger = logging.getLogger(__name__)

#: The stage's name in the report's timing table.
TIMING = "evaluate planning"
#: The pickled planning tables and settings, relative to the run directory.
TABLES_FILE = "plan/tables.pkl"
CONFIG_FILE = "plan/config.pkl"


def planned_models(profile: ReproduceProfile, checkpoints: dict[str, dict[int, Path]]) -> dict[str, Path]:
    """The checkpoints planned: the family's and the given family's chosen ones, first training seed."""
    planned = (*FAMILY, *profile.given_planned)
    return {name: checkpoints[name][profile.seed] for name in planned if name in checkpoints}


def run_plan(
    out: Path,
    inputs: RunInputs,
    checkpoints: dict[str, dict[int, Path]],
    config: PlanEvalConfig,
    progress: bool = False,
) -> PlanOutput:
    """Closed loops of every forecaster on every registered task's test episodes, and their tables.

    Args:
        out: the run directory (its ``data/comad`` test split is read).
        inputs: the run's profile (models planned, first seed).
        checkpoints: model name -> seed -> checkpoint (the train stage's).
        config: the planning evaluation (:func:`~manicast.reproduce.profile.plan_config`).
        progress: show progress bars.
    """
    t0 = time.perf_counter()
    tables, recordings = plan_tasks(
        out, planned_models(inputs.profile, checkpoints), inputs.profile, config, progress
    )
    seconds = {TIMING: time.perf_counter() - t0}
    files = {
        task: {
            model: [str(recording_file(out, task, rec)) for rec in recs] for model, recs in by_model.items()
        }
        for task, by_model in recordings.items()
    }
    return PlanOutput(
        dump_object(out, TABLES_FILE, tables),
        files,
        dump_object(out, CONFIG_FILE, config),
        seconds,
        loaded=(tables, recordings, config),
    )


def recording_file(out: Path, task: str, rec: Recording) -> Path:
    """Where :func:`~manicast.sim.evaluate.run_planning` saved ``rec``, relative to ``out``.

    Raises:
        ValueError: if the file is not there.
    """
    rel = Path("plan") / task / "recordings" / task / str(rec.meta["episode"])
    rel = rel / f"{float(rec.meta['segment'][0]):07.2f}s_{rec.meta['forecaster']}.npz"
    if not (out / rel).is_file():
        raise ValueError(
            f"{out / rel}: the closed-loop recording of {task}/{rec.meta['forecaster']} is missing"
        )
    return rel


def load_recordings(
    out: Path, files: dict[str, dict[str, list[str]]]
) -> dict[str, dict[str, list[Recording]]]:
    """The recordings a plan record names, read back (task -> forecaster -> runs)."""
    return {
        task: {model: [Recording.load(out / f) for f in paths] for model, paths in by_model.items()}
        for task, by_model in files.items()
    }


def read_back(
    out: Path, record: PlanOutput
) -> tuple[dict[str, PlanningTable], dict[str, Any], PlanEvalConfig]:
    """The tables, recordings and settings a plan record names, read back from ``out``."""
    tables, config = load_object(out, record.tables), load_object(out, record.config)
    return tables, load_recordings(out, record.recordings), config


def plan_tasks(
    out: Path, checkpoints: dict[str, Path], profile: ReproduceProfile, config: PlanEvalConfig, progress: bool
) -> tuple[dict[str, PlanningTable], dict[str, dict[str, list[Recording]]]]:
    """Every registered task's closed loops; writes its ``table.md``, ``table.csv``, ``results.json``."""
    from manicast.data.comad import read_comad_directory
    from manicast.report.tables import planning_csv, planning_markdown
    from manicast.tasks.registry import TASK_SPECS

    forecasters: dict[str, Any] = {name: name for name in BASELINES}
    forecasters.update({recipe: str(path) for recipe, path in checkpoints.items()})
    if profile.plan_models is not None:
        forecasters = {k: v for k, v in forecasters.items() if k in profile.plan_models}
    episodes = read_comad_directory(out / "data" / "comad", splits=("test",))
    tables: dict[str, PlanningTable] = {}
    recordings: dict[str, dict[str, list[Recording]]] = {}
    for task, spec in TASK_SPECS.items():
        eps = [e for e in episodes if e.task == (spec.recordings or task)]
        if not eps:
            logger.warning("no test episode of %s: its planning table is left out", spec.recordings or task)
            continue
        task_dir = out / "plan" / task
        recs = run_planning(eps, task, forecasters, config, out=task_dir / "recordings", progress=progress)
        table = planning_table(task, recs, config)
        task_dir.mkdir(parents=True, exist_ok=True)
        (task_dir / "table.md").write_text(planning_markdown(table), encoding="utf-8")
        (task_dir / "table.csv").write_text(planning_csv(table), encoding="utf-8")
        (task_dir / "results.json").write_text(json.dumps(table.to_dict(), indent=1), encoding="utf-8")
        tables[task], recordings[task] = table, recs
    return tables, recordings
