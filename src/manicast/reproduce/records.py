"""The typed records the stages of ``reproduce`` hand each other, written to ``OUT/stages/``.

Each stage (:data:`STAGES`) is a module with one entry function; what it returns is one record
here, written as ``OUT/stages/<stage>.json`` next to the stage's own files, so a later run reads it
back instead of running the stage again (``manicast reproduce --from plan --out OUT``: the data,
the trained checkpoints and the forecasting evaluation are read back; the closed loops, the
conformal stage, the figures and the report are recomputed). Paths in a record are relative to
``OUT``. Objects that JSON does not hold (the forecasting evaluation's per-window arrays, the
planning tables) are pickled beside their stage's files and named in its record. What the whole
run was asked (profile, ``--base``, ``--set``, levels, real motion) is ``OUT/stages/inputs.json``
(:class:`RunInputs`).
"""

from __future__ import annotations

import dataclasses
import json
import pickle
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from manicast.reproduce.profile import RealMotion, ReproduceProfile

#: The stages, in the order they run; ``--from STAGE`` reruns that one and every later one.
STAGES: tuple[str, ...] = ("data", "train", "forecast", "plan", "risk", "figures", "report")
#: Directory of the records inside a run directory.
RECORDS_DIR = "stages"
#: Version of the records' layout (a run written by another layout is refused by ``--from``).
RECORDS_VERSION = 1

R = TypeVar("R")
#: Field metadata of what a record holds in memory only (the objects its files hold), never written.
TRANSIENT = {"transient": True}


@dataclass(frozen=True)
class RunInputs:
    """What the run was asked: its profile and the options every stage reads.

    Attributes:
        profile: the reproduction's scale.
        base: the ``--base`` checkpoint, or None.
        overrides: ``--set KEY=VALUE`` closed-loop fields.
        alphas: the conformal stage's miss levels (empty: not run).
        adaptive: the conformal stage also plans with ACI.
        real: real motion (corpora, held-out recordings).
        supported: control name -> whether the training code knows its transitions source.
    """

    profile: ReproduceProfile
    base: str | None = None
    overrides: tuple[str, ...] = ()
    alphas: tuple[float, ...] = ()
    adaptive: bool = False
    real: RealMotion = field(default_factory=RealMotion)
    supported: dict[str, bool] = field(default_factory=dict)

    @property
    def controls(self) -> list[str]:
        """The controls trained (those the training code supports)."""
        return [name for name, ok in self.supported.items() if ok]

    @property
    def base_path(self) -> Path | None:
        """``base`` as a path."""
        return None if self.base is None else Path(self.base)


@dataclass
class DataOutput:
    """The data stage: the generated episodes (``OUT/data/comad``) and corpus (``OUT/data/corpus``).

    Attributes:
        comad: the generator's summary of the episodes (``episodes``: relative paths; ``tasks``: per task).
        corpus: the corpus generator's summary, or None (not generated: ``--corpus`` without
            ``--with-generated``).
        seconds: stage name (as in the report's timing table) -> wall time, seconds.
    """

    comad: dict[str, Any]
    corpus: dict[str, Any] | None
    seconds: dict[str, float] = field(default_factory=dict)


@dataclass
class TrainOutput:
    """The train stage: every checkpoint of the family (``OUT/runs/``).

    Attributes:
        checkpoints: model name -> training seed -> best checkpoint (relative to ``OUT``, or
            absolute for a given Base).
        records: one per training run: ``model``, ``seed``, ``checkpoint``, ``best_val_loss_mm``,
            ``seconds``, ``train_windows``.
        seconds: wall times, seconds.
    """

    checkpoints: dict[str, dict[int, str]]
    records: list[dict[str, Any]]
    seconds: dict[str, float] = field(default_factory=dict)

    def paths(self, out: Path) -> dict[str, dict[int, Path]]:
        """``checkpoints`` as paths under ``out``."""
        return {m: {s: out / p for s, p in by_seed.items()} for m, by_seed in self.checkpoints.items()}


@dataclass
class ForecastOutput:
    """The forecast stage: Table 1 on the test split (``OUT/forecast/``) and the real-motion section.

    Attributes:
        evaluation: the pickled :class:`~manicast.forecast.evaluate.EvaluationResult`
            (``forecast/evaluation.pkl``).
        result: that result in memory (the run that made it; not written: read ``evaluation``).
        real_markdown: the real-motion section (``--real-eval``), or None.
        real_entry: its results.json entry, or None.
        seconds: wall times, seconds.
    """

    evaluation: str
    real_markdown: str | None = None
    real_entry: dict[str, Any] | None = None
    seconds: dict[str, float] = field(default_factory=dict)
    result: Any = field(default=None, repr=False, compare=False, metadata=TRANSIENT)


@dataclass
class PlanOutput:
    """The plan stage: the closed loops of every task (``OUT/plan/<task>/``).

    Attributes:
        tables: the pickled task -> :class:`~manicast.tasks.metrics.table.PlanningTable`
            (``plan/tables.pkl``).
        recordings: task -> forecaster -> recording files (``.npz``) in (episode, segment) order.
        config: the planning evaluation's settings (``asdict`` of its
            :class:`~manicast.sim.evaluate.PlanEvalConfig`; the pickled object is ``plan/config.pkl``).
        seconds: wall times, seconds.
        loaded: ``(tables, recordings, config)`` in memory (the run that made them; not written).
    """

    tables: str
    recordings: dict[str, dict[str, list[str]]]
    config: str
    seconds: dict[str, float] = field(default_factory=dict)
    loaded: Any = field(default=None, repr=False, compare=False, metadata=TRANSIENT)


@dataclass
class RiskOutput:
    """The risk (conformal) stage (``OUT/conformal/``; nothing without levels).

    Attributes:
        results: results.json's keys of the stage (``coverage``, ``conformal``, ...).
        markdown: the report's section, or None (not run).
        deviations: the report's deviation lines of the stage.
        seconds: wall times, seconds.
    """

    results: dict[str, Any] = field(default_factory=dict)
    markdown: str | None = None
    deviations: list[str] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)


@dataclass
class FiguresOutput:
    """The figures stage: figure key -> file relative to ``OUT`` (``OUT/figures/``)."""

    figures: dict[str, str]
    seconds: dict[str, float] = field(default_factory=dict)


@dataclass
class ReportOutput:
    """The report stage: ``report.md``, ``results.json``, ``timings.json``, ``config.json`` (relative)."""

    report: str
    results: str
    rerun: dict[str, Any] | None = None
    seconds: dict[str, float] = field(default_factory=dict)


#: Stage -> the record type it writes.
RECORD_TYPES: dict[str, type] = {
    "data": DataOutput,
    "train": TrainOutput,
    "forecast": ForecastOutput,
    "plan": PlanOutput,
    "risk": RiskOutput,
    "figures": FiguresOutput,
    "report": ReportOutput,
}


def record_path(out: Path, stage: str) -> Path:
    """``OUT/stages/<stage>.json``."""
    return Path(out) / RECORDS_DIR / f"{stage}.json"


def write_record(out: Path, stage: str, record: Any) -> Path:
    """Write a stage's record as JSON (its fields, the layout version and the stage's name)."""
    path = record_path(out, stage)
    path.parent.mkdir(parents=True, exist_ok=True)
    transient = [f.name for f in dataclasses.fields(record) if f.metadata.get("transient")]
    plain = asdict(dataclasses.replace(record, **dict.fromkeys(transient)))  # no copy of the objects
    data = {
        "stage": stage,
        "version": RECORDS_VERSION,
        **{k: v for k, v in plain.items() if k not in transient},
    }
    path.write_text(json.dumps(data, indent=1, default=str), encoding="utf-8")
    return path


def read_record(out: Path, stage: str, kind: type[R]) -> R:
    """Read a stage's record written by :func:`write_record`.

    Raises:
        ValueError: naming the file, when it is missing, of another layout or stage, or lacks a field.
    """
    path = record_path(out, stage)
    if not path.is_file():
        raise ValueError(
            f"{path}: no record of stage {stage!r}: rerun from an earlier stage (--from), or the whole run"
        )
    data = json.loads(path.read_text(encoding="utf-8"))
    if data.pop("version", None) != RECORDS_VERSION or data.pop("stage", None) != stage:
        raise ValueError(f"{path}: not a version-{RECORDS_VERSION} record of stage {stage!r}")
    names = {f.name for f in dataclasses.fields(kind) if not f.metadata.get("transient")}  # type: ignore[arg-type]
    missing = sorted(n for n in names if n not in data and n != "seconds")
    if missing:
        raise ValueError(f"{path}: record of stage {stage!r} lacks field(s) {missing}")
    if kind is TrainOutput:  # JSON keys are strings: seeds back to integers
        data["checkpoints"] = {m: {int(s): p for s, p in v.items()} for m, v in data["checkpoints"].items()}
    return kind(**{k: v for k, v in data.items() if k in names})


def write_inputs(out: Path, inputs: RunInputs) -> Path:
    """Write ``OUT/stages/inputs.json``."""
    return write_record(out, "inputs", inputs)


def read_inputs(out: Path) -> RunInputs:
    """Read ``OUT/stages/inputs.json`` back into a :class:`RunInputs` (tuples restored).

    Raises:
        ValueError: naming the file, when it is missing or not a record of this layout.
    """
    path = record_path(out, "inputs")
    if not path.is_file():
        raise ValueError(f"{path}: no record of the run's inputs: {out} is no reproduce run of this layout")
    data = json.loads(path.read_text(encoding="utf-8"))
    if data.pop("version", None) != RECORDS_VERSION or data.pop("stage", None) != "inputs":
        raise ValueError(f"{path}: not a version-{RECORDS_VERSION} record of the run's inputs")
    return RunInputs(
        profile=profile_from_dict(data["profile"]),
        base=data["base"],
        overrides=tuple(data["overrides"]),
        alphas=tuple(float(a) for a in data["alphas"]),
        adaptive=bool(data["adaptive"]),
        real=RealMotion(
            corpus=tuple(data["real"]["corpus"]),
            with_generated=bool(data["real"]["with_generated"]),
            evaluate=tuple(data["real"]["evaluate"]),
        ),
        supported=dict(data["supported"]),
    )


def profile_from_dict(data: dict[str, Any]) -> ReproduceProfile:
    """A :class:`ReproduceProfile` from its ``asdict`` read back from JSON (lists become tuples again)."""

    def tup(value: Any) -> Any:
        return tuple(tup(v) for v in value) if isinstance(value, list) else value

    return ReproduceProfile(**{k: tup(v) for k, v in data.items()})


def dump_object(out: Path, rel: str, obj: Any) -> str:
    """Pickle ``obj`` to ``OUT/rel`` (an artefact JSON does not hold); returns ``rel``."""
    path = Path(out) / rel
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:
        pickle.dump(obj, fh, protocol=pickle.HIGHEST_PROTOCOL)
    return rel


def load_object(out: Path, rel: str) -> Any:
    """Read an object written by :func:`dump_object` (only this run's own files: pickle runs code).

    Raises:
        ValueError: naming the file when it is missing.
    """
    path = Path(out) / rel
    if not path.is_file():
        raise ValueError(f"{path}: missing (named in {Path(out) / RECORDS_DIR})")
    with open(path, "rb") as fh:
        return pickle.load(fh)  # noqa: S301 - the run's own artefact, written by dump_object
