"""The paper's recipes by name, the quick profile, and what a run changes from the paper.

:data:`RECIPES` holds the paper's defaults of each recipe (the table in
:mod:`~manicast.forecast.training.config`); :func:`recipe_config` resolves one with the quick profile
and overrides; :func:`deviations` records what a resolved run changes from the paper, for each
checkpoint.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

from manicast.forecast.checkpoint import architecture_for_config, get_architecture
from manicast.forecast.mlp import MLPConfig
from manicast.forecast.training.augment import AugmentConfig
from manicast.forecast.training.config import PAPER_ARCHITECTURE, PAPER_EPOCHS, RECIPE_NAMES, TrainConfig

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
#:   starts as CUR, instead of the paper's STS-GCN. Why, measured: :data:`QUICK_ARCHITECTURE_NOTE`
#:   (the report states it among the deviations). Without ``--quick`` (and for the release
#:   checkpoints) the paper's STS-GCN is trained.
#: * batch 128 (more updates for the same compute), validation on every 5th window (``val_stride``).
#: * Adam at lr 1e-3 for Base and Scratch (x0.1 for the last of 4 rounds): Base 4000 iterations on the
#:   corpus windowed at stride 2 (neighbouring 25 Hz windows are nearly the same example), Scratch
#:   1000 iterations. Fine-tuning: 1000 iterations at lr 3e-4, constant (the paper: 50 epochs of ~380
#:   steps at 1e-4).
#:
#: Chosen by the validation split of the generated CoMaD-scale data (seed 0, batch 128, all-joints
#: ADE in mm; CUR 35.41), with the training step of
#: :func:`~manicast.forecast.training.steps.train_step` on one thread, under shared load: Scratch
#: 1000 / 1500 iterations 31.69 / 31.50; Base 2000 / 4000 iterations 40.89 / 40.15 (on CoMaD; it is
#: trained on the corpus); FineTuned from the 4000-iteration Base, 1000 iterations at lr 3e-4 / 1e-3:
#: 31.57 / 31.69 (from the 2000-iteration Base: 31.70 / 31.75; 300 iterations at 1e-4 / 3e-4 / 1e-3:
#: 32.45 / 32.13 / 32.15). CPU seconds of the training steps alone: Base ~35, Scratch and a fine-tune
#: ~9 (measured under shared load; validation and data preparation come on top).
#:
#: With this profile through :func:`~manicast.forecast.training.loop.train` (seed 0, validation split,
#: all-joints ADE in mm after the last round; CUR 35.41): Scratch 31.66, FineTuned 31.58, ManiCast
#: 31.76, ManiCast-T 32.28, ManiCast-W 31.75, the controls ``random`` 31.80 and ``shuffled`` 31.71;
#: annotated-transition wrist ADE FineTuned 61.94, ManiCast 60.98, ManiCast-T 61.07, ManiCast-W 60.93.
#: CPU seconds per run, data preparation and validation included (shared load): Base 49, Scratch 17,
#: fine-tunes 12-22.
#:
#: Why the quick profile trains the residual MLP, not STS-GCN (issue 21 part 4; a deviation line of the
#: report). ``benchmarks/stsgcn_learning.py`` on the quick 0.3 h corpus (seed 0, the quick Base's
#: windowing and schedule, batch 128, one thread; validation all-joints ADE) and
#: ``benchmarks/bench_stsgcn.py`` (training step, 1 thread), 2-core AMD EPYC under load 12-19.
QUICK_ARCHITECTURE_NOTE = (
    "Architecture (quick profile): the residual MLP instead of the paper's STS-GCN for every learned "
    "model. Measured on the quick 0.3 h corpus (seed 0, batch 128, validation all-joints ADE; CUR "
    "168.7 mm): the MLP after the quick Base's 4,000 steps (lr 1e-3) 88.7 mm in 61 CPU s; STS-GCN "
    "(with predict_offsets) on the same CPU time (700 steps, 52-55 CPU s) 92.4 / 91.8 mm at lr "
    "3e-3 / 1e-2; over the same 4,000 steps (lr 3e-3) 80.6 mm in 335 CPU s (the MLP at its own better "
    "lr not measured at this budget). Kept: on equal compute the MLP is better. A training "
    "step costs STS-GCN 70 ms of CPU against the MLP's 14 ms (1 thread, shared load; 1.54x less than "
    "the STS-GCN step before issue 21, 107 ms). Per step STS-GCN with predict_offsets learns faster "
    "(800 steps: 90.8 vs 97.7 mm); the paper's STS-GCN without it starts ~1 m off and learns slower "
    "(108.8 mm at 800 steps, lr 1e-2); BatchNorm's running statistics are not the cause (eval mode "
    "within 0.6 mm of re-estimated statistics)."
)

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

#: **Base for real people, chosen on validation and not adopted** (issue 21 part 3;
#: ``benchmarks/real_motion_transfer.py``, docs/real_motion.md): overrides of the quick Base with which
#: the MLP takes the last observed pose as input as well as the history's offsets from it
#: (``pose_input``), has dropout 0.5, and trains on windows mirrored left-right and scaled by a
#: body-size factor in [0.9, 1.1]. Chosen on validation data only (train on Bandai Namco 2, score on
#: Bandai Namco 1; in-place all-joints error at 1 s vs CUR, seeds 0 / 1): the quick profile +27.5 /
#: +24.5 %, these overrides +16.7 / +17.8 % (locomotion -63 % both). On held-out people (leave one CMU
#: subject out, the KTH handover) they were no better than the quick profile (CMU 01 in-place +31.0 vs
#: +30.5 %, KTH at 280 ms 29-31 vs 20-21 mm), so the quick profile keeps its network;
#: ``recipe_config("base", quick=True, **REAL_MOTION_BASE)`` trains them.
REAL_MOTION_BASE: dict[str, Any] = {
    "model": MLPConfig(dropout=0.5, pose_input=True),
    "augment": AugmentConfig(mirror=True, scale=0.1),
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
    Giving ``steps_per_epoch`` replaces the quick profile's budget. Changing ``architecture`` without
    giving ``model`` trains that architecture's default config.

    Args:
        recipe: one of :data:`~manicast.forecast.training.config.RECIPE_NAMES`.
        quick: apply :data:`QUICK`.
        **overrides: any :class:`~manicast.forecast.training.config.TrainConfig` field; ``None`` values
            are ignored.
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
    if "architecture" in given and "model" not in given:
        profile.pop("model", None)  # another architecture: its defaults, not the profile's network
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
    if changes.get("architecture", base.architecture) != base.architecture and "model" not in changes:
        changes["model"] = None  # the named architecture's defaults, not the recipe's network
    if quick:
        changes["quick"] = True
    return dataclasses.replace(base, **changes)


#: TrainConfig fields that are bookkeeping, not training settings (left out of :func:`deviations`).
_NOT_SETTINGS = frozenset({"recipe", "seed", "device", "quick", "eval_batch_size", "architecture", "model"})


def deviations(config: TrainConfig, model: Any = None) -> dict[str, list[Any]]:
    """What a run changes from the paper's recipe: ``{field: [value, paper value]}``, JSON-ready.

    Training settings are compared with :data:`RECIPES` ``[config.recipe]``; the architecture (the
    model actually trained, ``model``, e.g. the base checkpoint's config for a fine-tune; default
    ``config.model``) with the paper's: another architecture than the STS-GCN is
    ``"architecture": [name, "stsgcn"]`` (its config is the checkpoint's ``model_config``); an
    STS-GCN's fields that differ from the paper's defaults are ``"model.<field>"``. Checkpoints keep
    this under ``metadata.extra["deviations"]`` so a report can label each model (e.g.
    ``predict_offsets``, ``architecture``).
    """
    paper = RECIPES[config.recipe].to_dict()
    mine = config.to_dict()
    out: dict[str, list[Any]] = {
        name: [mine[name], paper[name]]
        for name in mine
        if name not in _NOT_SETTINGS and mine[name] != paper[name]
    }
    model = config.model if model is None else model
    name = architecture_for_config(model).name
    if name != PAPER_ARCHITECTURE:
        out["architecture"] = [name, PAPER_ARCHITECTURE]  # its config is the checkpoint's model_config
        return out
    arch = _plain(model)
    for field_name, value in _plain(get_architecture(PAPER_ARCHITECTURE).config_cls()).items():
        if arch[field_name] != value:
            out[f"model.{field_name}"] = [arch[field_name], value]
    return out


def _plain(config: Any) -> dict[str, Any]:
    """A config's fields, JSON-ready (tuples as lists)."""
    return config.to_dict() if hasattr(config, "to_dict") else dataclasses.asdict(config)
