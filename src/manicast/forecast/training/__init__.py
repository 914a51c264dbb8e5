"""Training the paper's forecaster family, on one CPU, one GPU or many (DDP).

One concept per module:

* :mod:`~manicast.forecast.training.config`: :class:`TrainConfig` (the recipe table, schedules, the
  architecture chosen by name from the checkpoint registry).
* :mod:`~manicast.forecast.training.recipes`: :data:`RECIPES`, the quick profile :data:`QUICK`,
  :func:`recipe_config`, :func:`deviations`.
* :mod:`~manicast.forecast.training.loss`: joint weights, the weighted per-joint error, and the loss
  options (a velocity term, per-step weights: ``TrainConfig.velocity_weight``, ``step_ramp``).
* :mod:`~manicast.forecast.training.data`: :class:`TrainingData` and :func:`prepare_data` (splits,
  windows, transition masks, the in-process window cache).
* :mod:`~manicast.forecast.training.sampling`: the batch samplers of the two schedules.
* :mod:`~manicast.forecast.training.steps`: :func:`train_step` and the validation objective.
* :mod:`~manicast.forecast.training.distributed`: the DDP context and collectives.
* :mod:`~manicast.forecast.training.runlog`: the run directory, ``config.json``, ``log.csv``,
  checkpoint metadata.
* :mod:`~manicast.forecast.training.loop`: :func:`train`, the epoch loop.
* :mod:`~manicast.forecast.training.throughput`: :func:`measure_train_throughput`.
"""

from manicast.forecast.training.config import (
    PAPER_ARCHITECTURE,
    RECIPE_NAMES,
    SCHEDULES,
    TRANSITION_SOURCES,
    TrainConfig,
)
from manicast.forecast.training.data import TrainingData, clear_prepared_cache, prepare_data
from manicast.forecast.training.loop import TrainResult, train
from manicast.forecast.training.recipes import QUICK, RECIPES, deviations, recipe_config, scale_milestones
from manicast.forecast.training.runlog import read_log
from manicast.forecast.training.throughput import measure_train_throughput

__all__ = [
    "PAPER_ARCHITECTURE",
    "QUICK",
    "RECIPES",
    "RECIPE_NAMES",
    "SCHEDULES",
    "TRANSITION_SOURCES",
    "TrainConfig",
    "TrainResult",
    "TrainingData",
    "clear_prepared_cache",
    "deviations",
    "measure_train_throughput",
    "prepare_data",
    "read_log",
    "recipe_config",
    "scale_milestones",
    "train",
]
