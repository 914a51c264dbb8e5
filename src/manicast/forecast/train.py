"""Training recipes of the paper's forecaster family, on one CPU, one GPU or many (DDP).

Recipes (paper, Sec. 5.1; hyper-parameters from the appendix and the authors' release):

============  ==========  ==========  ======  ====================  ========  ==============
recipe        data        init        lr      MultiStepLR           f (Q_T)   joint weights
============  ==========  ==========  ======  ====================  ========  ==============
base          corpus      random      1e-2    15/25/35/40, x0.1     0         1
scratch       CoMaD       random      1e-2    15/25/35/40, x0.1     0         1
finetuned     CoMaD       base        1e-4    none                  0         1
manicast      CoMaD       base        1e-4    none                  1/2       1
manicast-t    CoMaD       base        1e-4    none                  1         1
manicast-w    CoMaD       base        1e-4    none                  1/2       wrists 5
============  ==========  ==========  ======  ====================  ========  ==============

All: 50 epochs, batch 256, Adam with weight decay 1e-5 (the release), no gradient clipping (the
release's default). ``f`` is the share of ``Q = (1 - f) P + f P_T`` given to the transition windows.

**Schedules.** What the release's ``src/finetune.py`` does: each epoch zips a shuffled loader over all
training windows ``P`` (batch 256) with a shuffled loader over the transition windows ``P_T`` (batch
``len(P_T) // len(P loader)``), and for each pair takes one optimizer step on the ``P`` batch and then
one on the ``P_T`` batch (flags ``--nontransitions`` / ``--transitions`` switch either off). So
ManiCast takes ``2 ceil(N / 256)`` steps per epoch, passes once over ``P`` and about once over
``P_T``, and in expectation each pair of steps follows the gradient of ``L(P) + L(P_T)``, i.e. of
``Q`` with ``f = 1/2``. What we do: ManiCast and ManiCast-W use ``schedule="alternate"``, that same
loop (:class:`~manicast.data.windows.AlternatingTransitionSampler`: a ``P`` step of ``batch_size``,
then a ``P_T`` step of the release's size, ``transition_batch_size`` to override it), so they see
every ``P`` window as often as FineTuned and get the ``P_T`` steps on top. FineTuned, Base and Scratch
take one ``P`` step per iteration, as the release. ManiCast-T (the release: ``--nontransitions 0``,
small ``P_T`` batches) keeps ``schedule="mixture"`` with ``f = 1``: full batches from ``P_T`` only,
``ceil(N / 256)`` of them per epoch (:class:`~manicast.data.windows.TransitionMixtureSampler`, which
can also mix ``Q`` inside each batch for any ``f``). An *iteration* is one step under ``"mixture"`` and
a ``P`` step plus a ``P_T`` step under ``"alternate"``; an epoch is ``ceil(N / batch)`` iterations,
or ``steps_per_epoch``, or the share of a ``max_iterations`` budget (the quick profile, :data:`QUICK`).

**Loss.** The weighted mean per-joint L2 distance in millimetres,
``sum_j w_j ||x_hat_j - x_j|| / sum_j w_j`` averaged over batch and frames. We normalise by
``sum_j w_j`` so that logged losses stay comparable mean distances in mm; the release multiplies the
error vectors by ``w_j`` and averages over joints (``sum_j w_j d_j / J``), the same objective up to a
constant factor (15/7 for wrist weight 5), which Adam is nearly blind to. Like the release, the loss is
in millimetres, which sets the relative strength of the weight decay.

**Validation** (best checkpoint). The same objective on the validation split, under the same mixture:
``(1 - f) L(val) + f L(val transitions)``; the release validated fine-tuning on all plus transition
windows. The best epoch by this loss is ``best.pt``; ``last.pt`` is the final epoch.

**Splits.** CoMaD episodes keep their ``metadata["split"]``; others are split 8:1:1 by episode with
``split_seed`` (:func:`~manicast.data.windows.split_episodes`).

**Transitions.** ``"annotated"``: the annotated windows (table setting counts as transition as a whole,
as in the release's reader); in reactive stirring only the reaching person's windows are transitions
(the release's intent: its stirring loop takes the annotated ``name`` only). ``"cost"``: the top
``delta`` % of each task's windows by ``C_max`` (:mod:`manicast.forecast.transition_costs`). Two
controls that must show no gain, both drawn with the run's ``seed`` (another draw for validation):
``"random"``, as many windows per task as the annotated ``P_T``, drawn uniformly from that task's
eligible windows (:func:`~manicast.data.windows.random_transition_mask`); ``"shuffled"``, the
annotated runs of each episode and person moved, keeping their lengths, to random non-overlapping
places of the same episode and person (:func:`~manicast.data.windows.shuffled_transition_mask`). A
task whose eligible windows are all transitions (table setting) is the same under both controls.

**Distributed.** When ``WORLD_SIZE > 1`` in the environment (``torchrun --nproc_per_node N``) the same
call trains with ``DistributedDataParallel`` (gloo on CPU, NCCL on GPU): every rank takes its slice of
each global batch, gradients are averaged, BatchNorm statistics are per rank within a step and
follow rank 0 between steps and at the end of each epoch, and only rank 0 writes files. Validation
is sharded and summed across ranks.
"""

from __future__ import annotations

import csv
import dataclasses
import datetime as _dt
import hashlib
import json
import logging
import math
import os
import time
from collections import OrderedDict
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch import nn
from tqdm.auto import tqdm

from manicast import __version__
from manicast.conventions import TASK_NAMES, canonical_task
from manicast.data.episode import Episode
from manicast.data.windows import (
    HEADINGS,
    AlternatingTransitionSampler,
    TransitionMixtureSampler,
    WindowConfig,
    WindowSet,
    make_window_set,
    random_transition_mask,
    reaching_person_mask,
    shuffled_transition_mask,
    split_episodes,
)
from manicast.device import parse_device
from manicast.forecast.checkpoint import (
    expected_for_windows,
    load_checkpoint,
    save_checkpoint,
    unwrap_model,
)
from manicast.forecast.mlp import MLPConfig, ResidualMLP
from manicast.forecast.stsgcn import STSGCN, STSGCNConfig
from manicast.forecast.transition_costs import TransitionCostConfig, cost_transitions
from manicast.rundirs import new_run_dir
from manicast.skeleton import FORECAST_JOINTS, WRIST_INDICES

logger = logging.getLogger(__name__)

RECIPE_NAMES = ("base", "scratch", "finetuned", "manicast", "manicast-t", "manicast-w")
TRANSITION_SOURCES = ("annotated", "cost", "random", "shuffled")
#: How batches are drawn: one stream from ``Q = (1 - f) P + f P_T``, or the release's P step + P_T step.
SCHEDULES = ("mixture", "alternate")
#: Architectures a run can train from scratch: checkpoint name -> (config class, model class,
#: :class:`TrainConfig` field holding its config). ``"stsgcn"`` is the paper's; ``"mlp"`` the quick
#: profile's (:mod:`manicast.forecast.mlp`).
ARCHITECTURES: dict[str, tuple[type, type, str]] = {
    "stsgcn": (STSGCNConfig, STSGCN, "model"),
    "mlp": (MLPConfig, ResidualMLP, "mlp"),
}
#: The paper's pre-training schedule: epochs after which the learning rate is multiplied by gamma.
PAPER_MILESTONES = (15, 25, 35, 40)
PAPER_EPOCHS = 50


@dataclass(frozen=True)
class TrainConfig:
    """One training run (defaults: the paper's pre-training; see :data:`RECIPES` for each recipe).

    Attributes:
        recipe: one of :data:`RECIPE_NAMES`.
        source: ``"corpus"`` (any motion corpus, no tasks) or ``"comad"`` (CoMaD-format task data).
        from_base: the recipe starts from a base checkpoint (``init``).
        epochs: passes over the training windows.
        batch_size: global batch size (split across DDP ranks).
        lr: Adam learning rate.
        milestones: epochs after which the learning rate is multiplied by ``gamma`` (empty: constant).
        gamma: learning-rate decay factor.
        weight_decay: Adam weight decay (the release: 1e-5).
        clip_grad_norm: max gradient norm, or None for no clipping (the release's default).
        transition_fraction: share ``f`` of each batch from the transition windows.
        wrist_weight: loss weight of each wrist joint (others 1).
        transitions: how the transition windows ``P_T`` are defined: ``"annotated"``, ``"cost"``, or one
            of the two controls ``"random"`` (as many windows as the annotated ``P_T``, drawn at random
            from the same tasks and eligible persons) and ``"shuffled"`` (the annotated runs moved to
            random places of the same episode and person); see the module docstring.
        delta_percent: for ``"cost"``: percentage of each task's windows kept as transitions.
        pot_position_m: for ``"cost"`` on stirring: the pot in the data's world frame, metres
            (None: the generated scene's pot).
        pot_radius_m: for ``"cost"`` on stirring: ``eps`` in metres.
        stirring_reaching_only: in reactive stirring, only the reaching person's windows are transitions
            (annotated or cost-defined).
        tasks: CoMaD tasks to train on (directory names); ignored for a corpus.
        heading: window heading convention, ``"none"`` (the paper) or ``"canonical"``.
        stride: model frames between consecutive training windows.
        split_seed: seed of the 8:1:1 episode split of data without splits.
        seed: seed of initialisation, dropout and batch order.
        steps_per_epoch: iterations per epoch; None: ``ceil(N_train / batch_size)``.
        schedule: ``"mixture"`` (each step's batch from ``Q = (1 - f) P + f P_T``) or ``"alternate"``
            (the release's ManiCast loop: one step on a ``P`` batch, then one on a ``P_T`` batch, per
            iteration; needs ``f = 1/2``).
        transition_batch_size: ``"alternate"`` only: batch size of the ``P_T`` steps; None: the
            release's ``N_T // ceil(N_train / batch_size)``.
        max_iterations: a budget of iterations for the whole run (the quick profile), spread evenly
            over ``epochs`` rounds of validation; None: ``epochs`` passes of ``steps_per_epoch``. An
            iteration is one optimizer step, or a ``P`` step plus a ``P_T`` step under ``"alternate"``.
        val_stride: model frames between validation windows; None: ``stride``.
        eval_batch_size: windows per forward pass in validation.
        device: ``"auto"`` (CUDA when present), ``"cpu"``, ``"cuda"`` or ``"cuda:N"``
            (:mod:`manicast.device`).
        quick: the run uses the quick profile (recorded for the record).
        architecture: the network trained from scratch, by checkpoint name: ``"stsgcn"`` (the paper's
            STS-GCN, configured by ``model``) or ``"mlp"`` (the quick profile's residual MLP, configured
            by ``mlp``; not in the paper). Ignored when starting from a checkpoint: its architecture is
            used, and the run's resolved config records it.
        model: the STS-GCN's architecture (used when ``architecture`` is ``"stsgcn"``).
        mlp: the residual MLP's architecture (used when ``architecture`` is ``"mlp"``).
    """

    recipe: str = "base"
    source: str = "corpus"
    from_base: bool = False
    epochs: int = PAPER_EPOCHS
    batch_size: int = 256
    lr: float = 1e-2
    milestones: tuple[int, ...] = PAPER_MILESTONES
    gamma: float = 0.1
    weight_decay: float = 1e-5
    clip_grad_norm: float | None = None
    transition_fraction: float = 0.0
    wrist_weight: float = 1.0
    transitions: str = "annotated"
    delta_percent: float = 10.0
    pot_position_m: tuple[float, float, float] | None = None
    pot_radius_m: float = 0.2
    stirring_reaching_only: bool = True
    tasks: tuple[str, ...] = TASK_NAMES
    heading: str = "none"
    stride: int = 1
    split_seed: int = 0
    seed: int = 0
    steps_per_epoch: int | None = None
    schedule: str = "mixture"
    transition_batch_size: int | None = None
    max_iterations: int | None = None
    val_stride: int | None = None
    eval_batch_size: int = 1024
    device: str = "auto"
    quick: bool = False
    architecture: str = "stsgcn"
    model: STSGCNConfig = field(default_factory=STSGCNConfig)
    mlp: MLPConfig = field(default_factory=MLPConfig)

    def __post_init__(self) -> None:
        if self.recipe not in RECIPE_NAMES:
            raise ValueError(f"TrainConfig.recipe must be one of {RECIPE_NAMES} (got {self.recipe!r})")
        if self.source not in ("corpus", "comad"):
            raise ValueError(f"TrainConfig.source must be 'corpus' or 'comad' (got {self.source!r})")
        for name in ("epochs", "batch_size", "stride", "eval_batch_size"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"TrainConfig.{name} must be a positive int (got {value!r})")
        for name in ("steps_per_epoch", "transition_batch_size", "max_iterations", "val_stride"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, int) or value < 1):
                raise ValueError(f"TrainConfig.{name} must be None or an int >= 1 (got {value!r})")
        if self.steps_per_epoch is not None and self.max_iterations is not None:
            raise ValueError(
                f"TrainConfig: give steps_per_epoch ({self.steps_per_epoch}) or max_iterations "
                f"({self.max_iterations}), not both"
            )
        if self.max_iterations is not None and self.max_iterations < self.epochs:
            raise ValueError(
                f"TrainConfig.max_iterations must be >= epochs {self.epochs} (got {self.max_iterations})"
            )
        for name in ("lr", "gamma"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"TrainConfig.{name} must be > 0 (got {value!r})")
        if not (math.isfinite(self.weight_decay) and self.weight_decay >= 0):
            raise ValueError(f"TrainConfig.weight_decay must be >= 0 (got {self.weight_decay!r})")
        if self.clip_grad_norm is not None and not self.clip_grad_norm > 0:
            raise ValueError(f"TrainConfig.clip_grad_norm must be None or > 0 (got {self.clip_grad_norm!r})")
        milestones = tuple(int(m) for m in self.milestones)
        if any(m < 1 for m in milestones) or list(milestones) != sorted(set(milestones)):
            raise ValueError(
                f"TrainConfig.milestones must be increasing epochs >= 1 (got {self.milestones!r})"
            )
        object.__setattr__(self, "milestones", milestones)
        if not 0.0 <= self.transition_fraction <= 1.0:
            raise ValueError(
                f"TrainConfig.transition_fraction must be in [0, 1] (got {self.transition_fraction!r})"
            )
        if self.schedule not in SCHEDULES:
            raise ValueError(f"TrainConfig.schedule must be one of {SCHEDULES} (got {self.schedule!r})")
        if self.schedule == "alternate" and self.transition_fraction != 0.5:
            raise ValueError(
                "TrainConfig.schedule 'alternate' weighs P and P_T steps equally (transition_fraction 0.5); "
                f"use schedule 'mixture' for f={self.transition_fraction!r}"
            )
        if self.transition_batch_size is not None and self.schedule != "alternate":
            raise ValueError(
                "TrainConfig.transition_batch_size is for schedule 'alternate' "
                f"(got schedule {self.schedule!r})"
            )
        if not (math.isfinite(self.wrist_weight) and self.wrist_weight > 0):
            raise ValueError(f"TrainConfig.wrist_weight must be > 0 (got {self.wrist_weight!r})")
        if self.transitions not in TRANSITION_SOURCES:
            raise ValueError(
                f"TrainConfig.transitions must be one of {TRANSITION_SOURCES} (got {self.transitions!r})"
            )
        if self.heading not in HEADINGS:
            raise ValueError(f"TrainConfig.heading must be one of {HEADINGS} (got {self.heading!r})")
        tasks = tuple(canonical_task(t) for t in self.tasks)
        if not tasks or len(set(tasks)) != len(tasks):
            raise ValueError(f"TrainConfig.tasks must be distinct tasks of {TASK_NAMES} (got {self.tasks!r})")
        object.__setattr__(self, "tasks", tasks)
        object.__setattr__(self, "device", str(parse_device(self.device, "TrainConfig.device")))
        if self.pot_position_m is not None:
            object.__setattr__(self, "pot_position_m", tuple(float(v) for v in self.pot_position_m))
        if isinstance(self.model, Mapping):
            object.__setattr__(self, "model", STSGCNConfig.from_dict(dict(self.model)))
        if isinstance(self.mlp, Mapping):
            object.__setattr__(self, "mlp", MLPConfig.from_dict(dict(self.mlp)))
        if self.architecture not in ARCHITECTURES:
            raise ValueError(
                f"TrainConfig.architecture must be one of {tuple(ARCHITECTURES)} (got {self.architecture!r})"
            )
        if not isinstance(self.model, STSGCNConfig):
            raise ValueError(f"TrainConfig.model must be an STSGCNConfig (got {self.model!r})")
        if not isinstance(self.mlp, MLPConfig):
            raise ValueError(f"TrainConfig.mlp must be an MLPConfig (got {self.mlp!r})")
        # Checked here so that a bad combination fails before any data is read.
        self.cost_config()

    def cost_config(self) -> TransitionCostConfig:
        """Settings of the cost-defined transitions."""
        return TransitionCostConfig(
            pot_position_m=self.pot_position_m,
            pot_radius_m=self.pot_radius_m,
            delta_percent=self.delta_percent,
        )

    def model_config(self) -> STSGCNConfig | MLPConfig:
        """The config of the network this run trains: ``model`` or ``mlp``, by ``architecture``."""
        return getattr(self, ARCHITECTURES[self.architecture][2])

    def with_model(self, model_config: STSGCNConfig | MLPConfig) -> TrainConfig:
        """This config training ``model_config``'s architecture (e.g. a fine-tune's init checkpoint's)."""
        for name, (config_cls, _, field_name) in ARCHITECTURES.items():
            if type(model_config) is config_cls:
                return dataclasses.replace(self, architecture=name, **{field_name: model_config})
        raise ValueError(
            f"TrainConfig.with_model: expected one of {[c[0].__name__ for c in ARCHITECTURES.values()]}, "
            f"found {type(model_config).__name__}"
        )

    def window_config(self) -> WindowConfig:
        """How the training data are cut into windows for this run."""
        arch = self.model_config()
        return WindowConfig(
            history=arch.history, horizon=arch.horizon, stride=self.stride, heading=self.heading
        )

    def val_window_config(self) -> WindowConfig:
        """How the validation data are cut into windows (``val_stride``, else ``stride``)."""
        return dataclasses.replace(self.window_config(), stride=self.val_stride or self.stride)

    def iterations_per_epoch(self, num_train: int) -> list[int]:
        """Iterations of each epoch for ``num_train`` training windows (see ``max_iterations``)."""
        if self.max_iterations is not None:
            share, extra = divmod(self.max_iterations, self.epochs)
            return [share + (1 if e < extra else 0) for e in range(self.epochs)]
        steps = self.steps_per_epoch or max(1, math.ceil(num_train / self.batch_size))
        return [steps] * self.epochs

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (tuples as lists)."""
        return json.loads(json.dumps(dataclasses.asdict(self)))


#: Paper defaults of every recipe.
RECIPES: dict[str, TrainConfig] = {
    "base": TrainConfig(recipe="base", source="corpus"),
    "scratch": TrainConfig(recipe="scratch", source="comad"),
    "finetuned": TrainConfig(recipe="finetuned", source="comad", from_base=True, lr=1e-4, milestones=()),
    "manicast": TrainConfig(
        recipe="manicast",
        source="comad",
        from_base=True,
        lr=1e-4,
        milestones=(),
        transition_fraction=0.5,
        schedule="alternate",
    ),
    "manicast-t": TrainConfig(
        recipe="manicast-t", source="comad", from_base=True, lr=1e-4, milestones=(), transition_fraction=1.0
    ),
    "manicast-w": TrainConfig(
        recipe="manicast-w",
        source="comad",
        from_base=True,
        lr=1e-4,
        milestones=(),
        transition_fraction=0.5,
        wrist_weight=5.0,
        schedule="alternate",
    ),
}

#: The quick profile (the quick reproduction, smoke runs). It expects CoMaD-scale data
#: (``generate_dataset(out, quick=False)``: 61 episodes, ~97k training windows) and the quick 0.3 h
#: corpus, and trains on a budget of iterations (``max_iterations``) instead of epochs: a quick run
#: sees a fraction of one pass, so epochs are only rounds of validation and checkpoints. Deviations
#: from the paper, all recorded in each checkpoint (``extra["deviations"]``):
#:
#: * ``architecture`` ``"mlp"`` for every learned model (Base, Scratch, and the fine-tuned family and
#:   the controls, which inherit it from Base): the residual MLP of :mod:`manicast.forecast.mlp`, which
#:   starts as CUR, instead of the paper's STS-GCN. On this budget the residual STS-GCN barely left
#:   CUR (validation all-joints ADE ~35.2 mm vs CUR 34.9 after 200-300 iterations, lead's measurement)
#:   and its eval-mode BatchNorm statistics lagged its train mode; the MLP has no normalisation.
#:   Without ``--quick`` (and for the release checkpoints) the paper's STS-GCN is trained.
#: * batch 128 (more updates for the same compute), validation on every 5th window (``val_stride``).
#: * Adam at lr 1e-3 for Base and Scratch (x0.1 for the last of 4 rounds): Base 4000 iterations on the
#:   corpus windowed at stride 2 (neighbouring 25 Hz windows are nearly the same example), Scratch
#:   1000 iterations. Fine-tuning: 1000 iterations at lr 3e-4, constant (the paper: 50 epochs of ~380
#:   steps at 1e-4).
#:
#: Chosen by the validation split of the generated CoMaD-scale data (seed 0, batch 128, all-joints
#: ADE in mm; CUR 35.41), with the training step of :func:`train_step` on one thread, under shared
#: load: Scratch 1000 / 1500 iterations 31.69 / 31.50; Base 2000 / 4000 iterations 40.89 / 40.15 (on
#: CoMaD; it is trained on the corpus); FineTuned from the 4000-iteration Base, 1000 iterations at lr
#: 3e-4 / 1e-3: 31.57 / 31.69 (from the 2000-iteration Base: 31.70 / 31.75; 300 iterations at 1e-4 /
#: 3e-4 / 1e-3: 32.45 / 32.13 / 32.15). CPU seconds of the training steps alone: Base ~35, Scratch and
#: a fine-tune ~9 (measured under shared load; validation and data preparation come on top).
#:
#: With this profile through :func:`train` (seed 0, validation split, all-joints ADE in mm after the
#: last round; CUR 35.41): Scratch 31.66, FineTuned 31.58, ManiCast 31.76, ManiCast-T 32.28,
#: ManiCast-W 31.75, the controls ``random`` 31.80 and ``shuffled`` 31.71; annotated-transition
#: wrist ADE FineTuned 61.94, ManiCast 60.98, ManiCast-T 61.07, ManiCast-W 60.93. CPU seconds per run,
#: data preparation and validation included (shared load): Base 49, Scratch 17, fine-tunes 12-22.
_QUICK_COMMON: dict[str, Any] = {"batch_size": 128, "val_stride": 5, "architecture": "mlp"}
_QUICK_PRETRAIN: dict[str, Any] = {**_QUICK_COMMON, "epochs": 4, "milestones": (3,), "lr": 1e-3}
_QUICK_FINETUNE: dict[str, Any] = {**_QUICK_COMMON, "max_iterations": 1000, "epochs": 4, "lr": 3e-4}
QUICK: dict[str, dict[str, Any]] = {
    "base": {**_QUICK_PRETRAIN, "max_iterations": 4000, "stride": 2},
    "scratch": {**_QUICK_PRETRAIN, "max_iterations": 1000},
    "finetuned": dict(_QUICK_FINETUNE),
    "manicast": dict(_QUICK_FINETUNE),
    "manicast-t": dict(_QUICK_FINETUNE),
    "manicast-w": dict(_QUICK_FINETUNE),
}


def scale_milestones(
    milestones: Sequence[int], epochs: int, reference_epochs: int = PAPER_EPOCHS
) -> tuple[int, ...]:
    """Milestones of a ``reference_epochs`` schedule moved to a run of ``epochs`` (same shape).

    ``(15, 25, 35, 40)`` of 50 epochs becomes ``(2, 3, 4, 5)`` of 6 (each at least 1, strictly increasing
    where the run is long enough; milestones that would fall at or after the last epoch are dropped).
    """
    out: list[int] = []
    for m in milestones:
        value = max(1, int(round(m * epochs / reference_epochs)), (out[-1] + 1) if out else 1)
        if value < epochs:
            out.append(value)
    return tuple(out)


def recipe_config(recipe: str, quick: bool = False, **overrides: Any) -> TrainConfig:
    """The resolved config of a recipe: paper defaults, then the quick profile, then ``overrides``.

    Changing ``epochs`` without giving ``milestones`` scales the active schedule (the quick profile's,
    else the paper's) to the new length (:func:`scale_milestones`); under the quick profile it also
    scales the iteration budget, so that an epoch keeps its length (``epochs=1`` is a short smoke run).
    Giving ``steps_per_epoch`` replaces the quick profile's budget.

    Args:
        recipe: one of :data:`RECIPE_NAMES`.
        quick: apply :data:`QUICK`.
        **overrides: any :class:`TrainConfig` field; ``None`` values are ignored.
    """
    if recipe not in RECIPES:
        raise ValueError(f"recipe: expected one of {RECIPE_NAMES}, found {recipe!r}")
    base = RECIPES[recipe]
    profile: dict[str, Any] = dict(QUICK[recipe]) if quick else {}
    given = {k: v for k, v in overrides.items() if v is not None}
    names = {f.name for f in dataclasses.fields(TrainConfig)}
    unknown = sorted(set(given) - names)
    if unknown:
        raise ValueError(f"TrainConfig: unknown field {unknown[0]!r}")
    if "steps_per_epoch" in given and "max_iterations" not in given:
        profile.pop("max_iterations", None)  # an explicit epoch length replaces the profile's budget
    if "epochs" in given and "max_iterations" in profile and "max_iterations" not in given:
        # Same iterations per epoch: the budget grows or shrinks with the number of epochs.
        per_epoch = profile["max_iterations"] / profile["epochs"]
        profile["max_iterations"] = max(int(given["epochs"]), int(round(per_epoch * int(given["epochs"]))))
    changes = {**profile, **given}
    if "epochs" in given and "milestones" not in given:
        # Keep the active schedule's shape (the quick profile's, else the paper's) over the new length.
        reference_epochs = profile.get("epochs", base.epochs) if "milestones" in profile else base.epochs
        reference = profile.get("milestones", base.milestones)
        changes["milestones"] = scale_milestones(reference, int(given["epochs"]), reference_epochs)
    if quick:
        changes["quick"] = True
    return dataclasses.replace(base, **changes)


#: TrainConfig fields that are bookkeeping, not training settings (left out of :func:`deviations`).
_NOT_SETTINGS = frozenset(
    {"recipe", "seed", "device", "quick", "eval_batch_size", "architecture", "model", "mlp"}
)


def deviations(config: TrainConfig, model: STSGCNConfig | MLPConfig | None = None) -> dict[str, list[Any]]:
    """What a run changes from the paper's recipe: ``{field: [value, paper value]}``, JSON-ready.

    Training settings are compared with :data:`RECIPES` ``[config.recipe]``; the architecture (the
    model actually trained, e.g. the base checkpoint's for a fine-tune) with the paper's: another
    architecture than the STS-GCN is ``"architecture": [name, "stsgcn"]`` (its config is the
    checkpoint's ``model_config``); an STS-GCN's fields that differ from the paper's :class:`STSGCNConfig`
    are ``"model.<field>"``. Checkpoints keep this under ``metadata.extra["deviations"]`` so a report
    can label each model (e.g. ``predict_offsets``, ``architecture``).
    """
    paper = RECIPES[config.recipe].to_dict()
    mine = config.to_dict()
    out: dict[str, list[Any]] = {
        name: [mine[name], paper[name]]
        for name in mine
        if name not in _NOT_SETTINGS and mine[name] != paper[name]
    }
    model = model or config.model_config()
    if isinstance(model, MLPConfig):
        out["architecture"] = ["mlp", "stsgcn"]  # its config is the checkpoint's model_config
        return out
    arch = model.to_dict()
    for name, value in STSGCNConfig().to_dict().items():
        if arch[name] != value:
            out[f"model.{name}"] = [arch[name], value]
    return out


# --------------------------------------------------------------------------------------------------
# Loss


def joint_weights(wrist_weight: float = 1.0, joints: Sequence[str] = FORECAST_JOINTS) -> torch.Tensor:
    """``(J,)`` float32 loss weights: ``wrist_weight`` at the wrists, 1 elsewhere."""
    weights = torch.ones(len(joints), dtype=torch.float32)
    if tuple(joints) == FORECAST_JOINTS:
        weights[list(WRIST_INDICES)] = float(wrist_weight)
    elif wrist_weight != 1.0:
        raise ValueError(f"wrist weights need the forecast joints {FORECAST_JOINTS} (got {tuple(joints)})")
    return weights


def per_window_weighted_error(
    pred: torch.Tensor, target: torch.Tensor, weights: torch.Tensor
) -> torch.Tensor:
    """Weighted mean per-joint L2 distance of each window.

    Args:
        pred: ``(B, T_fut, J, 3)`` forecast positions in metres.
        target: ``(B, T_fut, J, 3)`` recorded positions in metres.
        weights: ``(J,)`` joint weights.

    Returns:
        ``(B,)`` ``mean_t sum_j w_j ||pred - target|| / sum_j w_j``, in metres.
    """
    distance = torch.linalg.vector_norm(pred - target, dim=-1)  # (B, T, J)
    return (distance * weights).sum(dim=-1).mean(dim=-1) / weights.sum()


def weighted_mpjpe(pred: torch.Tensor, target: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """The training loss: batch mean of :func:`per_window_weighted_error`, in metres (scalar)."""
    return per_window_weighted_error(pred, target, weights).mean()


# --------------------------------------------------------------------------------------------------
# Data


@dataclass
class TrainingData:
    """Windows of one run, pre-stacked for fast batching.

    Attributes:
        train: training windows.
        val: validation windows.
        train_transition: ``(N_train,)`` bool transition mask used for ``P_T``.
        val_transition: ``(N_val,)`` bool transition mask of the validation windows.
        description: where the data came from (a path, or a description of in-memory episodes).
        fingerprint: hex digest of the windows and masks.
        tasks: tasks present in the training windows.
        episodes: number of episodes per split.
    """

    train: WindowSet
    val: WindowSet
    train_transition: np.ndarray
    val_transition: np.ndarray
    description: str
    fingerprint: str
    tasks: tuple[str, ...]
    episodes: dict[str, int]


def _read(
    data: str | Path | Sequence[Episode], read_options: Mapping[str, Any] | None
) -> tuple[list[Episode], str]:
    if isinstance(data, str | os.PathLike):
        path = Path(data)
        if not path.exists():
            raise FileNotFoundError(f"{path}: no such data directory or file")
        from manicast.data.io import read_episodes  # the reader dispatch (CoMaD, CMU, BVH, AMASS, ...)

        return list(read_episodes(path, **dict(read_options or {}))), str(path)
    episodes = list(data)
    if not all(isinstance(ep, Episode) for ep in episodes):
        raise ValueError("data: expected a path or a sequence of Episode objects")
    return episodes, f"<{len(episodes)} episodes in memory>"


def _eligible_persons(windows: WindowSet, episodes: Sequence[Episode], reaching_only: bool) -> np.ndarray:
    """``(N,)`` bool: windows whose person may be in a transition (stirring: the reaching person only)."""
    if not reaching_only:
        return np.ones(len(windows), dtype=bool)
    return reaching_person_mask(windows, episodes)


def _fingerprint(*arrays: np.ndarray) -> str:
    digest = hashlib.blake2b(digest_size=16)
    for array in arrays:
        array = np.ascontiguousarray(array)
        digest.update(str((array.dtype.str, array.shape)).encode())
        digest.update(memoryview(array.reshape(-1).view(np.uint8)))  # no copy of the (large) arrays
    return digest.hexdigest()


@dataclass
class _Windowed:
    """Split and windowed episodes (what :func:`prepare_data` keeps between runs on the same data)."""

    train: WindowSet
    val: WindowSet
    eligible: dict[str, np.ndarray]
    description: str
    episodes: dict[str, int]
    windows_digest: str


#: Windowed data of recent runs, keyed by the data's files (size, mtime) and the windowing settings.
#: Training the family on one data directory in one process then reads and windows it once.
_WINDOWED: OrderedDict[tuple[Any, ...], _Windowed] = OrderedDict()
_WINDOWED_MAX = 2


def clear_prepared_cache() -> None:
    """Forget the windowed data that :func:`prepare_data` keeps between runs (frees its memory)."""
    _WINDOWED.clear()


def _data_key(
    config: TrainConfig, data: str | Path | Sequence[Episode], read_options: Mapping[str, Any] | None
) -> tuple[Any, ...] | None:
    """A key that changes whenever the data's files or the windowing change; None for in-memory data."""
    if not isinstance(data, str | os.PathLike):
        return None
    path = Path(data)
    if not path.exists():
        return None
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    stamps = tuple(
        (str(p.relative_to(path)) if p != path else p.name, p.stat().st_size, p.stat().st_mtime_ns)
        for p in files
        if not any(part.startswith(".") for part in p.relative_to(path).parts)  # readers' caches
    )
    return (
        str(path.resolve()),
        stamps,
        repr(sorted((read_options or {}).items())),
        config.source,
        config.tasks if config.source == "comad" else (),
        config.split_seed,
        config.stirring_reaching_only,
        config.window_config(),
        config.val_window_config(),
    )


def _window_data(
    config: TrainConfig, data: str | Path | Sequence[Episode], read_options: Mapping[str, Any] | None
) -> _Windowed:
    key = _data_key(config, data, read_options)
    if key is not None and key in _WINDOWED:
        _WINDOWED.move_to_end(key)
        logger.debug("%s: windows reused from an earlier run in this process", key[0])
        return _WINDOWED[key]
    episodes, description = _read(data, read_options)
    if config.source == "comad":
        found = sorted({str(ep.task) for ep in episodes})
        episodes = [ep for ep in episodes if ep.task in config.tasks]
        if not episodes:
            raise ValueError(
                f"{description}: tasks: expected episodes of {list(config.tasks)}, found tasks {found}"
            )
    if not episodes:
        raise ValueError(f"{description}: no episodes to train on")
    splits = split_episodes(episodes, seed=config.split_seed)
    if not splits["val"] and len(splits["train"]) > 1:
        moved = splits["train"].pop()
        splits["val"].append(moved)
        logger.warning(
            "%s: no validation episode in the split; using %r for validation", description, moved.name
        )
    if not splits["train"] or not splits["val"]:
        raise ValueError(
            f"{description}: split: need at least one train and one val episode "
            f"(got {len(splits['train'])} train, {len(splits['val'])} val)"
        )
    configs = {"train": config.window_config(), "val": config.val_window_config()}
    parts = {k: make_window_set(splits[k], configs[k]) for k in ("train", "val")}
    for key_, windows in parts.items():
        if len(windows) == 0:
            raise ValueError(f"{description}: {key_} split: no complete {configs[key_].length}-frame window")
    eligible = {
        k: _eligible_persons(parts[k], splits[k], config.stirring_reaching_only) for k in ("train", "val")
    }
    train, val = parts["train"], parts["val"]
    out = _Windowed(
        train=train,
        val=val,
        eligible=eligible,
        description=description,
        episodes={k: len(v) for k, v in splits.items()},
        windows_digest=_fingerprint(train.history, train.future, val.history, val.future),
    )
    if key is not None:
        _WINDOWED[key] = out
        while len(_WINDOWED) > _WINDOWED_MAX:
            _WINDOWED.popitem(last=False)
    return out


def transition_mask(config: TrainConfig, windows: WindowSet, eligible: np.ndarray, split: str) -> np.ndarray:
    """``(N,)`` bool: the windows of ``P_T`` under ``config.transitions``.

    ``"annotated"`` and ``"cost"`` as the module docstring says; the controls start from the annotated
    ``P_T`` and keep its size per task (``"random"``) or per episode and person (``"shuffled"``), drawn with
    ``config.seed`` (a different draw for the validation ``split``).
    """
    if config.transitions == "cost":
        return cost_transitions(windows, config.cost_config(), eligible)
    annotated = windows.is_transition & eligible
    seed = config.seed * 2 + (1 if split == "val" else 0)
    if config.transitions == "random":
        return random_transition_mask(windows, annotated, eligible, seed)
    if config.transitions == "shuffled":
        return shuffled_transition_mask(windows, annotated, eligible, seed)
    return annotated


def prepare_data(
    config: TrainConfig, data: str | Path | Sequence[Episode], read_options: Mapping[str, Any] | None = None
) -> TrainingData:
    """Read, filter, split and window the data of a run, and mark its transition windows.

    Reading and windowing a data directory is done once per process: later runs on the same files
    with the same windowing settings reuse the windows (see :func:`clear_prepared_cache`); the
    transition masks are made for each run. The returned window sets are shared with those runs:
    read them, do not modify them in place.

    Args:
        config: the run.
        data: a data directory/file for :func:`manicast.data.io.read_episodes`, or episodes.
        read_options: keyword options of the reader (e.g. ``smpl_skeleton=`` for AMASS).

    Raises:
        ValueError: when nothing is left to train or validate on, or a recipe that needs transition
            windows finds none.
    """
    windowed = _window_data(config, data, read_options)
    train, val, description = windowed.train, windowed.val, windowed.description
    masks = {
        split: transition_mask(config, windows, windowed.eligible[split], split)
        for split, windows in (("train", train), ("val", val))
    }
    if config.transition_fraction > 0 and not masks["train"].any():
        raise ValueError(
            f"{description}: transitions={config.transitions}: recipe {config.recipe} samples transition "
            f"windows (f={config.transition_fraction}) but the training split has none"
        )
    return TrainingData(
        train=train,
        val=val,
        train_transition=masks["train"],
        val_transition=masks["val"],
        description=description,
        fingerprint=_fingerprint(
            np.frombuffer(bytes.fromhex(windowed.windows_digest), np.uint8), masks["train"], masks["val"]
        ),
        tasks=tuple(sorted({str(t) for t in train.task if t})),
        episodes=dict(windowed.episodes),
    )


# --------------------------------------------------------------------------------------------------
# Distributed context


@dataclass(frozen=True)
class _Dist:
    rank: int = 0
    world_size: int = 1
    device: torch.device = torch.device("cpu")
    owns_group: bool = False

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def _setup_distributed(device_pref: str) -> _Dist:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    spec = parse_device(device_pref).check_available()
    use_cuda = spec.uses_cuda
    if world <= 1:
        return _Dist(device=spec.resolve())
    rank = int(os.environ["RANK"])
    local_rank = int(os.environ.get("LOCAL_RANK", rank))
    owns = not dist.is_initialized()
    if owns:
        dist.init_process_group(backend="nccl" if use_cuda else "gloo")
    if use_cuda:
        torch.cuda.set_device(local_rank)
    return _Dist(
        rank=rank,
        world_size=world,
        device=torch.device(f"cuda:{local_rank}" if use_cuda else "cpu"),
        owns_group=owns,
    )


def _all_sum(values: list[float], ctx: _Dist) -> list[float]:
    if ctx.world_size == 1:
        return values
    tensor = torch.tensor(values, dtype=torch.float64, device=ctx.device)
    dist.all_reduce(tensor, op=dist.ReduceOp.SUM)
    return tensor.tolist()


def _sync_buffers(model: nn.Module, ctx: _Dist) -> None:
    """Rank 0's buffers (BatchNorm running statistics) on every rank.

    DDP broadcasts them at the start of each forward, but the last training forward of an epoch then
    updates them locally; validation and checkpoints need the same model on every rank.
    """
    if ctx.world_size == 1:
        return
    for buffer in model.buffers():
        dist.broadcast(buffer, src=0)


def _broadcast_object(value: Any, ctx: _Dist) -> Any:
    if ctx.world_size == 1:
        return value
    box = [value]
    dist.broadcast_object_list(box, src=0)
    return box[0]


# --------------------------------------------------------------------------------------------------
# Steps


def train_step(
    model: nn.Module,
    optimizer: torch.optim.Optimizer,
    history: torch.Tensor,
    future: torch.Tensor,
    weights: torch.Tensor,
    clip_grad_norm: float | None,
) -> torch.Tensor:
    """One optimizer step on a batch (the step :func:`train` and :func:`measure_train_throughput` run).

    Args:
        model: the forecaster (or its DDP wrapper), in train mode.
        optimizer: its optimizer.
        history: ``(B, T_hist, J, 3)`` observed positions in metres.
        future: ``(B, T_fut, J, 3)`` recorded future positions in metres.
        weights: ``(J,)`` joint weights.
        clip_grad_norm: max gradient norm, or None.

    Returns:
        The detached scalar loss in millimetres.
    """
    loss = weighted_mpjpe(model(history), future, weights) * 1000.0
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    if clip_grad_norm is not None:
        nn.utils.clip_grad_norm_(model.parameters(), clip_grad_norm)
    optimizer.step()
    return loss.detach()


@torch.no_grad()
def _validate(
    model: nn.Module,
    history: torch.Tensor,
    future: torch.Tensor,
    is_transition: torch.Tensor,
    weights: torch.Tensor,
    batch_size: int,
    ctx: _Dist,
) -> dict[str, float]:
    """Sums over this rank's shard, then over ranks: mean errors in mm over all and transition windows.

    ``model`` must be the bare module, not its DDP wrapper: shards may differ in chunk count, and the
    wrapper's buffer broadcast is a collective every rank would have to join.
    """
    model.eval()
    index = torch.arange(ctx.rank, history.shape[0], ctx.world_size, device=history.device)
    ones = torch.ones_like(weights)
    wrist = torch.zeros_like(weights)
    wrist[list(WRIST_INDICES)] = 1.0
    sums = torch.zeros(8, dtype=torch.float64, device=history.device)
    for chunk in index.split(batch_size):
        pred = model(history[chunk])
        target = future[chunk]
        tr = is_transition[chunk].to(torch.float64)
        errors = [
            per_window_weighted_error(pred, target, w).to(torch.float64) for w in (weights, ones, wrist)
        ]
        sums[0] += chunk.numel()
        sums[1] += tr.sum()
        for k, e in enumerate(errors):
            sums[2 + k] += e.sum()
            sums[5 + k] += (e * tr).sum()
    n, n_tr, *rest = _all_sum(sums.tolist(), ctx)
    mm = 1000.0
    out = {
        "n": n,
        "n_transition": n_tr,
        "loss_all": rest[0] / max(n, 1) * mm,
        "mpjpe": rest[1] / max(n, 1) * mm,
        "wrist": rest[2] / max(n, 1) * mm,
        "loss_transition": rest[3] / n_tr * mm if n_tr else math.nan,
        "mpjpe_transition": rest[4] / n_tr * mm if n_tr else math.nan,
        "wrist_transition": rest[5] / n_tr * mm if n_tr else math.nan,
    }
    model.train()
    return out


def _objective(val: Mapping[str, float], transition_fraction: float) -> float:
    if transition_fraction == 0 or not val["n_transition"]:
        return val["loss_all"]
    return (1.0 - transition_fraction) * val["loss_all"] + transition_fraction * val["loss_transition"]


# --------------------------------------------------------------------------------------------------
# Runs


@dataclass
class TrainResult:
    """What a run produced.

    Attributes:
        out_dir: the run directory.
        best_checkpoint: ``out_dir / "best.pt"`` (best validation loss).
        last_checkpoint: ``out_dir / "last.pt"`` (final epoch).
        best_epoch: 0-based epoch of ``best.pt``.
        best_val_loss_mm: its validation loss in millimetres.
        history: one dict per epoch (the rows of ``log.csv``).
        seconds: wall time of the run in seconds.
        config: the resolved config.
        num_train_windows: training windows.
        num_val_windows: validation windows.
        model: the trained network after the last epoch (bare module, eval mode, on the run's device).
        optimizer_steps: optimizer steps taken.
        windows_seen: training windows drawn per stream (``"all"``: ``P``, ``"transition"``: ``P_T``,
            ``"mixture"``: batches mixing both), summed over ranks.
    """

    out_dir: Path
    best_checkpoint: Path
    last_checkpoint: Path
    best_epoch: int
    best_val_loss_mm: float
    history: list[dict[str, float]]
    seconds: float
    config: TrainConfig
    num_train_windows: int
    num_val_windows: int
    model: nn.Module
    optimizer_steps: int = 0
    windows_seen: dict[str, int] = field(default_factory=dict)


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


def default_run_dir(recipe: str, runs_root: str | Path = "runs") -> Path:
    """Create ``runs/train-<recipe>/<UTC timestamp>/``, suffixed when taken (``rundirs.new_run_dir``)."""
    return new_run_dir(None, f"train-{recipe}", runs_root)


def _prepare_out(out: str | Path | None, recipe: str, runs_root: str | Path) -> Path:
    """The run directory, created: new or empty (no run overwrites another, :mod:`manicast.rundirs`)."""
    return new_run_dir(out, f"train-{recipe}", runs_root)


def _build_model(
    config: TrainConfig, init: str | Path | None, window_config: WindowConfig
) -> tuple[nn.Module, str]:
    if init is None:
        _, model_cls, _ = ARCHITECTURES[config.architecture]
        return model_cls(config.model_config()), ""
    expected = expected_for_windows(window_config, include_heading=True)
    model, meta = load_checkpoint(init, expected=expected)
    if meta.architecture not in ARCHITECTURES:
        raise ValueError(
            f"{init}: architecture: expected one of {tuple(ARCHITECTURES)}, found {meta.architecture!r}"
        )
    if meta.architecture != config.architecture:
        logger.info(
            "%s: fine-tuning its architecture %r (the config named %r)",
            init,
            meta.architecture,
            config.architecture,
        )
    return model, str(init)


def _seed_everything(seed: int) -> None:
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)


Sampler = TransitionMixtureSampler | AlternatingTransitionSampler


def make_sampler(
    config: TrainConfig, is_transition: np.ndarray, iterations: int, rank: int = 0, world_size: int = 1
) -> Sampler:
    """The batch sampler of a run: the mixture ``Q`` in one stream, or the release's P / P_T alternation.

    Args:
        config: the run (``schedule``, ``batch_size``, ``transition_fraction``, ``seed``).
        is_transition: ``(N_train,)`` bool mask of ``P_T``.
        iterations: iterations of the first epoch (changed per epoch by the trainer).
        rank: this process's rank.
        world_size: number of processes.
    """
    if config.schedule == "alternate":
        return AlternatingTransitionSampler(
            is_transition,
            batch_size=config.batch_size,
            transition_batch_size=config.transition_batch_size,
            num_iterations=iterations,
            seed=config.seed,
            rank=rank,
            world_size=world_size,
        )
    return TransitionMixtureSampler(
        is_transition,
        batch_size=config.batch_size,
        transition_fraction=config.transition_fraction,
        num_batches=iterations,
        seed=config.seed,
        rank=rank,
        world_size=world_size,
    )


def _set_iterations(sampler: Sampler, iterations: int) -> None:
    if isinstance(sampler, AlternatingTransitionSampler):
        sampler.num_iterations = iterations
    else:
        sampler.num_batches = iterations


def _source(sampler: Sampler, step: int) -> str:
    if isinstance(sampler, AlternatingTransitionSampler):
        return sampler.source(step)
    if sampler.n_transition == 0:
        return "all"
    return "transition" if sampler.n_all == 0 else "mixture"


def _batches(sampler: Sampler, device: torch.device) -> Iterator[torch.Tensor]:
    for idx in sampler:
        yield torch.from_numpy(idx).to(device)


def train(
    recipe: str | TrainConfig,
    data: str | Path | Sequence[Episode],
    out: str | Path | None = None,
    *,
    init: str | Path | None = None,
    read_options: Mapping[str, Any] | None = None,
    progress: bool = False,
    runs_root: str | Path = "runs",
) -> TrainResult:
    """Train one recipe and write its run directory.

    Writes ``config.json`` (the resolved config, data and environment), ``log.csv`` (one row per epoch:
    train and validation losses in mm), ``best.pt`` and ``last.pt`` (self-describing checkpoints).

    Args:
        recipe: a recipe name (paper defaults) or a resolved :class:`TrainConfig` (see :func:`recipe_config`).
        data: a data directory for :func:`manicast.data.io.read_episodes` (a motion corpus for ``base``,
            CoMaD-format data for the others), or the episodes themselves.
        out: the run directory; default :func:`default_run_dir`. A directory holding files is refused.
        init: the base checkpoint of the fine-tuning recipes (required for them, refused for the others);
            it must match the joints, rates, history, horizon and heading of this run.
        read_options: keyword options of the reader.
        progress: show progress bars (rank 0 only).
        runs_root: root of default run directories.

    Returns:
        A :class:`TrainResult` (on every rank; files are written by rank 0).

    Raises:
        ValueError: for inconsistent settings, unusable data or a checkpoint that does not fit.
    """
    config = RECIPES[recipe] if isinstance(recipe, str) and recipe in RECIPES else recipe
    if not isinstance(config, TrainConfig):
        raise ValueError(f"recipe: expected one of {RECIPE_NAMES} or a TrainConfig, found {recipe!r}")
    if config.from_base and init is None:
        raise ValueError(
            f"init: recipe {config.recipe} fine-tunes a base checkpoint: pass --init BASE.pt "
            "(train one with `manicast train base`) (got None)"
        )
    if not config.from_base and init is not None:
        raise ValueError(f"init: recipe {config.recipe} trains from random weights (got {str(init)!r})")
    ctx = _setup_distributed(config.device)
    try:
        return _train(config, data, out, init, read_options, progress, runs_root, ctx)
    finally:
        if ctx.owns_group:
            dist.destroy_process_group()


def _train(
    config: TrainConfig,
    data: str | Path | Sequence[Episode],
    out: str | Path | None,
    init: str | Path | None,
    read_options: Mapping[str, Any] | None,
    progress: bool,
    runs_root: str | Path,
    ctx: _Dist,
) -> TrainResult:
    start = time.perf_counter()
    window_config = config.window_config()
    _seed_everything(config.seed)
    model, init_path = _build_model(config, init, window_config)
    if init_path:
        config = config.with_model(unwrap_model(model).config)
        window_config = config.window_config()
    bundle = prepare_data(config, data, read_options)
    out_dir = Path(
        _broadcast_object(str(_prepare_out(out, config.recipe, runs_root)) if ctx.is_main else None, ctx)
    )
    device = ctx.device
    model.to(device).train()
    # Same initial weights on every rank (DDP also broadcasts them), different dropout masks per rank.
    torch.manual_seed(config.seed * 1000 + ctx.rank + 1)
    net: nn.Module = model
    if ctx.world_size > 1:
        net = nn.parallel.DistributedDataParallel(
            model, device_ids=[device.index] if device.type == "cuda" else None
        )

    def stack(a: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32)).to(device)

    train_hist, train_fut = stack(bundle.train.history), stack(bundle.train.future)
    val_hist, val_fut = stack(bundle.val.history), stack(bundle.val.future)
    val_tr = torch.from_numpy(bundle.val_transition).to(device)
    weights = joint_weights(config.wrist_weight).to(device)

    iterations = config.iterations_per_epoch(len(bundle.train))
    if config.batch_size < ctx.world_size:
        raise ValueError(f"batch_size: expected >= world size {ctx.world_size}, found {config.batch_size}")
    sampler = make_sampler(config, bundle.train_transition, iterations[0], ctx.rank, ctx.world_size)
    optimizer = torch.optim.Adam(net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    scheduler = torch.optim.lr_scheduler.MultiStepLR(
        optimizer, milestones=list(config.milestones), gamma=config.gamma
    )

    metadata = {
        "architecture": config.architecture,
        "model_config": dataclasses.asdict(unwrap_model(model).config),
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
            "init": init_path,
            "world_size": ctx.world_size,
            "num_train_windows": len(bundle.train),
            "num_val_windows": len(bundle.val),
            "num_train_transition": int(bundle.train_transition.sum()),
            "transitions": config.transitions,
            "schedule": config.schedule,
            "transition_batch_size": getattr(sampler, "transition_batch_size", None),
            "iterations": sum(iterations),
            "optimizer_steps": sum(iterations) * (2 if config.schedule == "alternate" else 1),
            "quick": config.quick,
            "predict_offsets": bool(getattr(unwrap_model(model).config, "predict_offsets", True)),
            "deviations": deviations(config, unwrap_model(model).config),
        },
    }
    if ctx.is_main:
        _write_config(out_dir / "config.json", config, bundle, window_config, init_path, ctx)
        logger.info(
            "%s: %d train windows (%d transition), %d val windows, %d iterations (%s) in %d epochs -> %s",
            config.recipe,
            len(bundle.train),
            int(bundle.train_transition.sum()),
            len(bundle.val),
            sum(iterations),
            config.schedule,
            config.epochs,
            out_dir,
        )
    log_file = out_dir / "log.csv"
    history: list[dict[str, float]] = []
    best = (math.inf, -1)
    seen = {"all": 0, "transition": 0, "mixture": 0}  # windows per stream, summed over ranks
    total_steps = 0
    show = progress and ctx.is_main
    epochs_bar = tqdm(range(config.epochs), desc=f"train {config.recipe}", unit="epoch", disable=not show)
    for epoch in epochs_bar:
        t_epoch = time.perf_counter()
        sampler.set_epoch(epoch)
        _set_iterations(sampler, iterations[epoch])
        lr = optimizer.param_groups[0]["lr"]
        total, count = torch.zeros((), dtype=torch.float64, device=device), 0
        for step, idx in enumerate(
            tqdm(
                _batches(sampler, device),
                total=len(sampler),
                desc=f"epoch {epoch + 1}",
                unit="step",
                leave=False,
                disable=not show,
            )
        ):
            loss = train_step(net, optimizer, train_hist[idx], train_fut[idx], weights, config.clip_grad_norm)
            total += loss.to(torch.float64) * idx.numel()
            count += idx.numel()
            seen[_source(sampler, step)] += idx.numel() * ctx.world_size
            total_steps += 1
        scheduler.step()
        _sync_buffers(model, ctx)
        train_sum, train_n = _all_sum([float(total), float(count)], ctx)
        val = _validate(model, val_hist, val_fut, val_tr, weights, config.eval_batch_size, ctx)
        val_loss = _objective(val, config.transition_fraction)
        if not math.isfinite(val_loss) or not math.isfinite(train_sum):
            raise ValueError(
                f"{out_dir}: epoch {epoch}: loss is not finite "
                f"(train {train_sum / max(train_n, 1)}, val {val_loss}); lower the learning rate"
            )
        row = {
            "epoch": epoch,
            "lr": lr,
            "train_loss_mm": train_sum / max(train_n, 1),
            "val_loss_mm": val_loss,
            "val_mpjpe_mm": val["mpjpe"],
            "val_wrist_mm": val["wrist"],
            "val_transition_mpjpe_mm": val["mpjpe_transition"],
            "val_transition_wrist_mm": val["wrist_transition"],
            "seconds": time.perf_counter() - t_epoch,
            "steps": total_steps,
        }
        history.append(row)
        improved = val_loss < best[0]
        if improved:
            best = (val_loss, epoch)
        if ctx.is_main:
            _append_log(log_file, row)
            extra = {**metadata["extra"], "windows_seen": dict(seen), "steps_done": total_steps}
            meta = {**metadata, "extra": extra, "epoch": epoch, "val_loss_mm": val_loss}
            if improved:
                save_checkpoint(out_dir / "best.pt", model, meta)
            save_checkpoint(out_dir / "last.pt", model, meta)
            logger.info(
                "%s epoch %d/%d: train %.1f mm, val %.1f mm (mpjpe %.1f, transition %.1f)%s",
                config.recipe,
                epoch + 1,
                config.epochs,
                row["train_loss_mm"],
                val_loss,
                val["mpjpe"],
                val["mpjpe_transition"],
                " *" if improved else "",
            )
        epochs_bar.set_postfix(train=f"{row['train_loss_mm']:.1f}", val=f"{val_loss:.1f}")
    epochs_bar.close()
    return TrainResult(
        out_dir=out_dir,
        best_checkpoint=out_dir / "best.pt",
        last_checkpoint=out_dir / "last.pt",
        best_epoch=best[1],
        best_val_loss_mm=best[0],
        history=history,
        seconds=time.perf_counter() - start,
        config=config,
        num_train_windows=len(bundle.train),
        num_val_windows=len(bundle.val),
        model=model.eval(),
        optimizer_steps=total_steps,
        windows_seen=dict(seen),
    )


def _write_config(
    path: Path, config: TrainConfig, bundle: TrainingData, window_config: WindowConfig, init: str, ctx: _Dist
) -> None:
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


def _append_log(path: Path, row: Mapping[str, float]) -> None:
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


# --------------------------------------------------------------------------------------------------
# Throughput


def measure_train_throughput(
    model: nn.Module | None = None,
    batch_size: int = 256,
    steps: int = 20,
    warmup: int = 3,
    num_windows: int = 4096,
    device: str | torch.device = "cpu",
    seed: int = 0,
) -> float:
    """Training throughput of the real training step, in windows per second.

    Runs ``warmup`` untimed then ``steps`` timed optimizer steps (index a pre-stacked window tensor,
    forward, weighted loss, backward, Adam) on random windows of realistic scale. The model is trained in
    place; pass a copy to keep yours.

    Args:
        model: the forecaster (default: a fresh paper-size :class:`STSGCN`).
        batch_size: windows per step.
        steps: timed steps.
        warmup: untimed steps first.
        num_windows: windows in the pre-stacked pool.
        device: where to run.
        seed: seed of the random windows and batches.

    Returns:
        Windows per second.
    """
    if steps < 1 or batch_size < 1:
        raise ValueError(f"steps and batch_size must be >= 1 (got {steps}, {batch_size})")
    device = torch.device(device)
    generator = torch.Generator().manual_seed(seed)
    model = (model if model is not None else STSGCN()).to(device).train()
    config = getattr(unwrap_model(model), "config", STSGCNConfig())
    j = config.joints
    history = (torch.randn(num_windows, config.history, j, 3, generator=generator) * 0.3).to(device)
    future = (torch.randn(num_windows, config.horizon, j, 3, generator=generator) * 0.3).to(device)
    weights = joint_weights(1.0, FORECAST_JOINTS if j == len(FORECAST_JOINTS) else tuple(map(str, range(j))))
    weights = weights.to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-4, weight_decay=1e-5)
    batches = torch.randint(0, num_windows, (warmup + steps, batch_size), generator=generator).to(device)

    def run(k: int) -> None:
        idx = batches[k]
        train_step(model, optimizer, history[idx], future[idx], weights, None)

    for k in range(warmup):
        run(k)
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    t0 = time.perf_counter()
    for k in range(warmup, warmup + steps):
        run(k)
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    return steps * batch_size / (time.perf_counter() - t0)
