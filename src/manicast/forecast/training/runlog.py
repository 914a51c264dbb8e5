"""What a run leaves behind: its directory, ``config.json``, ``log.csv`` and checkpoint metadata.

The directory comes from :func:`manicast.rundirs.new_run_dir` (``runs/train-<recipe>/<UTC timestamp>/``
by default; an explicit directory must be new or empty: no run overwrites another). ``config.json``
holds the resolved config, the data and the environment; ``log.csv`` one row per epoch (losses in mm);
the checkpoints (``best.pt``, ``last.pt``) the metadata of :func:`checkpoint_metadata`.
"""

from __future__ import annotations

import csv
import dataclasses
import datetime as _dt
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from torch import nn

from manicast import __version__
from manicast.data.windows import WindowConfig
from manicast.forecast.checkpoint import config_fields, unwrap_model
from manicast.forecast.training.config import TrainConfig
from manicast.forecast.training.data import TrainingData
from manicast.forecast.training.distributed import DistContext
from manicast.forecast.training.recipes import deviations
from manicast.rundirs import new_run_dir

LOG_FIELDS = (
    "epoch",
    "lr",
    "train_loss_mm",
    "val_loss_mm",
    "val_mpjpe_mm",
    "val_wrist_mm",
    "val_transition_mpjpe_mm",
    "val_transition_wrist_mm",
    "seconds",
    "steps",
)


def run_dir(out: str | Path | None, recipe: str, runs_root: str | Path) -> Path:
    """The created, empty run directory: ``out``, or ``runs_root/train-<recipe>/<UTC timestamp>/``.

    Raises:
        DataError: ``out`` holds files already or cannot be a directory.
    """
    return new_run_dir(out, f"train-{recipe}", runs_root)


def write_config(
    path: Path,
    config: TrainConfig,
    bundle: TrainingData,
    window_config: WindowConfig,
    init: str,
    ctx: DistContext,
) -> None:
    """Write the run's ``config.json``: the resolved config, windows, data and environment."""
    payload = {
        "command": "train",
        "recipe": config.recipe,
        "train_config": config.to_dict(),
        "window_config": json.loads(json.dumps(dataclasses.asdict(window_config))),
        "data": {
            "path": bundle.description,
            "fingerprint": bundle.fingerprint,
            "tasks": list(bundle.tasks),
            "episodes": bundle.episodes,
            "train_windows": len(bundle.train),
            "train_transition_windows": int(bundle.train_transition.sum()),
            "val_windows": len(bundle.val),
            "val_transition_windows": int(bundle.val_transition.sum()),
        },
        "init": init,
        "world_size": ctx.world_size,
        "device": str(ctx.device),
        "package_version": __version__,
        "torch_version": torch.__version__,
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    path.write_text(json.dumps(payload, indent=2) + "\n", encoding="utf-8")


def append_log(path: Path, row: Mapping[str, float]) -> None:
    """Append one epoch's row (:data:`LOG_FIELDS`) to ``log.csv``, with the header when it is new."""
    new = not path.exists()
    with path.open("a", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=LOG_FIELDS)
        if new:
            writer.writeheader()
        writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})


def read_log(path: str | Path) -> list[dict[str, float]]:
    """Rows of a run's ``log.csv`` as floats (``epoch`` as int)."""
    with Path(path).open(newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    return [{k: (int(v) if k == "epoch" else float(v)) for k, v in row.items()} for row in rows]


def checkpoint_metadata(
    config: TrainConfig,
    model: nn.Module,
    window_config: WindowConfig,
    bundle: TrainingData,
    init: str,
    extra: Mapping[str, Any],
) -> dict[str, Any]:
    """The metadata every checkpoint of the run carries (the epoch's own fields are added per save).

    Args:
        config: the resolved run (its architecture is the model's).
        model: the network (bare or wrapped).
        window_config: the training windows' settings.
        bundle: the run's data.
        init: the base checkpoint, ``""`` for none.
        extra: the run's counts and settings, stored under ``extra`` with ``init``, the model's
            ``predict_offsets`` and :func:`~manicast.forecast.training.recipes.deviations`.
    """
    model_config = getattr(unwrap_model(model), "config", None)
    return {
        "architecture": config.architecture,
        "model_config": config_fields(model),
        "joints": tuple(window_config.joints),
        "model_rate_hz": window_config.model_rate_hz,
        "history": window_config.history,
        "horizon": window_config.horizon,
        "heading": window_config.heading,
        "normalisation": "none",
        "recipe": config.recipe,
        "train_config": config.to_dict(),
        "data_path": bundle.description,
        "data_fingerprint": bundle.fingerprint,
        "tasks": bundle.tasks,
        "seed": config.seed,
        "extra": {
            "init": init,
            **extra,
            "quick": config.quick,
            "predict_offsets": bool(getattr(model_config, "predict_offsets", True)),
            "deviations": deviations(config, model_config),
        },
    }
