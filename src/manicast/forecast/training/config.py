"""What one training run does: :class:`TrainConfig`, the paper's recipes and the quick profile.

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

**Architecture.** The network is chosen by name from the checkpoint registry
(:func:`manicast.forecast.checkpoint.get_architecture`): ``architecture`` names it and ``model`` is its
config (None: the architecture's defaults). A new architecture is trained by registering it; nothing
here names one except :data:`PAPER_ARCHITECTURE`, the paper's, against which :func:`deviations` compares.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from manicast.conventions import TASK_NAMES, canonical_task
from manicast.data.windows import HEADINGS, RESAMPLE_METHODS, WindowConfig
from manicast.device import parse_device
from manicast.forecast.checkpoint import architecture_for_config, architecture_names, get_architecture
from manicast.forecast.training.augment import AugmentConfig
from manicast.forecast.transition_costs import TransitionCostConfig

RECIPE_NAMES = ("base", "scratch", "finetuned", "manicast", "manicast-t", "manicast-w")
TRANSITION_SOURCES = ("annotated", "cost", "random", "shuffled")
#: How batches are drawn: one stream from ``Q = (1 - f) P + f P_T``, or the release's P step + P_T step.
SCHEDULES = ("mixture", "alternate")
#: The paper's architecture (STS-GCN), the reference of :func:`deviations`.
PAPER_ARCHITECTURE = "stsgcn"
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
        velocity_weight: weight (>= 0) of the training loss's velocity term: the weighted mean L2
            distance between forecast and true frame-to-frame displacements (metres per 40 ms model
            frame, the first from the last observed frame), added to the position error
            (:mod:`~manicast.forecast.training.loss`); 0: none (the paper).
        step_ramp: per-step weights of the training loss, a linear ramp of mean 1 over the horizon's
            frames, in ``[-1, 1]``: ``> 0`` weighs the horizon's end more (1: weight 0 at the first
            frame, 2 at the last), ``< 0`` its start; 0: uniform (the paper). Validation and the
            best epoch stay on the position error.
        transitions: how the transition windows ``P_T`` are defined: ``"annotated"``, ``"cost"``, or one
            of the two controls ``"random"`` (as many windows as the annotated ``P_T``, drawn at random
            from the same tasks and eligible persons) and ``"shuffled"`` (the annotated runs moved to
            random places of the same episode and person); see :mod:`~manicast.forecast.training.data`.
        delta_percent: for ``"cost"``: percentage of each task's windows kept as transitions.
        pot_position_m: for ``"cost"`` on stirring: the pot in the data's world frame, metres
            (None: the generated scene's pot).
        pot_radius_m: for ``"cost"`` on stirring: ``eps`` in metres.
        stirring_reaching_only: in reactive stirring, only the reaching person's windows are transitions
            (annotated or cost-defined).
        tasks: CoMaD tasks to train on (directory names); ignored for a corpus.
        heading: window heading convention, ``"none"`` (the paper) or ``"canonical"``.
        resample: how recordings are brought to 25 Hz: ``"nearest"`` (the release's frame indices)
            or ``"linear"`` (interpolated at exact 40 ms steps; for 30 fps sources, where the
            nearest frame steps 33 or 67 ms); see :mod:`manicast.data.windows`.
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
        architecture: the network trained from scratch, by its registered name
            (:func:`~manicast.forecast.checkpoint.architecture_names`): ``"stsgcn"`` (the paper's
            STS-GCN), ``"mlp"`` (the quick profile's residual MLP; not in the paper), or any architecture
            added with :func:`~manicast.forecast.checkpoint.register_architecture`. Ignored when
            starting from a checkpoint: its architecture is used, and the run's resolved config records it.
        model: the architecture's config (an instance of its registered config class, or its fields as
            a mapping); None: the config class's defaults. Its ``history`` and ``horizon`` set the
            windows.
        augment: training-time augmentation
            (:class:`~manicast.forecast.training.augment.AugmentConfig`, or its fields as a mapping);
            None: none (the paper).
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
    velocity_weight: float = 0.0
    step_ramp: float = 0.0
    transitions: str = "annotated"
    delta_percent: float = 10.0
    pot_position_m: tuple[float, float, float] | None = None
    pot_radius_m: float = 0.2
    stirring_reaching_only: bool = True
    tasks: tuple[str, ...] = TASK_NAMES
    heading: str = "none"
    resample: str = "nearest"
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
    architecture: str = PAPER_ARCHITECTURE
    model: Any = None
    augment: Any = None

    def __post_init__(self) -> None:
        if self.recipe not in RECIPE_NAMES:
            raise ValueError(f"TrainConfig.recipe must be one of {RECIPE_NAMES} (got {self.recipe!r})")
        if self.source not in ("corpus", "comad"):
            raise ValueError(f"TrainConfig.source must be 'corpus' or 'comad' (got {self.source!r})")
        _check_lengths(self)
        _check_optimiser(self)
        _check_sampling(self)
        _check_data(self)
        object.__setattr__(self, "device", str(parse_device(self.device, "TrainConfig.device")))
        object.__setattr__(self, "model", _resolve_model(self.architecture, self.model))
        try:
            object.__setattr__(self, "augment", AugmentConfig.from_any(self.augment))
        except ValueError as err:
            raise ValueError(f"TrainConfig.{err}") from None
        # Checked here so that a bad combination fails before any data is read.
        self.cost_config()

    def cost_config(self) -> TransitionCostConfig:
        """Settings of the cost-defined transitions."""
        return TransitionCostConfig(
            pot_position_m=self.pot_position_m,
            pot_radius_m=self.pot_radius_m,
            delta_percent=self.delta_percent,
        )

    def with_model(self, model_config: Any) -> TrainConfig:
        """This config training ``model_config``'s architecture (e.g. a fine-tune's init checkpoint's)."""
        try:
            arch = architecture_for_config(model_config)
        except ValueError as err:
            raise ValueError(f"TrainConfig.with_model: {err}") from None
        return dataclasses.replace(self, architecture=arch.name, model=model_config)

    def window_config(self) -> WindowConfig:
        """How the training data are cut into windows for this run (the model's history and horizon)."""
        return WindowConfig(
            history=self.model.history,
            horizon=self.model.horizon,
            stride=self.stride,
            heading=self.heading,
            resample=self.resample,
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


def _check_lengths(config: TrainConfig) -> None:
    """Counts of epochs, batches, strides and iterations."""
    for name in ("epochs", "batch_size", "stride", "eval_batch_size"):
        value = getattr(config, name)
        if not isinstance(value, int) or value < 1:
            raise ValueError(f"TrainConfig.{name} must be a positive int (got {value!r})")
    for name in ("steps_per_epoch", "transition_batch_size", "max_iterations", "val_stride"):
        value = getattr(config, name)
        if value is not None and (not isinstance(value, int) or value < 1):
            raise ValueError(f"TrainConfig.{name} must be None or an int >= 1 (got {value!r})")
    if config.steps_per_epoch is not None and config.max_iterations is not None:
        raise ValueError(
            f"TrainConfig: give steps_per_epoch ({config.steps_per_epoch}) or max_iterations "
            f"({config.max_iterations}), not both"
        )
    if config.max_iterations is not None and config.max_iterations < config.epochs:
        raise ValueError(
            f"TrainConfig.max_iterations must be >= epochs {config.epochs} (got {config.max_iterations})"
        )


def _check_optimiser(config: TrainConfig) -> None:
    """Learning rate, decay, clipping and milestones (normalised to a tuple of ints)."""
    for name in ("lr", "gamma"):
        value = getattr(config, name)
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"TrainConfig.{name} must be > 0 (got {value!r})")
    if not (math.isfinite(config.weight_decay) and config.weight_decay >= 0):
        raise ValueError(f"TrainConfig.weight_decay must be >= 0 (got {config.weight_decay!r})")
    if config.clip_grad_norm is not None and not config.clip_grad_norm > 0:
        raise ValueError(f"TrainConfig.clip_grad_norm must be None or > 0 (got {config.clip_grad_norm!r})")
    milestones = tuple(int(m) for m in config.milestones)
    if any(m < 1 for m in milestones) or list(milestones) != sorted(set(milestones)):
        raise ValueError(f"TrainConfig.milestones must be increasing epochs >= 1 (got {config.milestones!r})")
    object.__setattr__(config, "milestones", milestones)


def _check_sampling(config: TrainConfig) -> None:
    """The transition share, the schedule and the loss's weights and terms."""
    if not 0.0 <= config.transition_fraction <= 1.0:
        raise ValueError(
            f"TrainConfig.transition_fraction must be in [0, 1] (got {config.transition_fraction!r})"
        )
    if config.schedule not in SCHEDULES:
        raise ValueError(f"TrainConfig.schedule must be one of {SCHEDULES} (got {config.schedule!r})")
    if config.schedule == "alternate" and config.transition_fraction != 0.5:
        raise ValueError(
            "TrainConfig.schedule 'alternate' weighs P and P_T steps equally (transition_fraction 0.5); "
            f"use schedule 'mixture' for f={config.transition_fraction!r}"
        )
    if config.transition_batch_size is not None and config.schedule != "alternate":
        raise ValueError(
            "TrainConfig.transition_batch_size is for schedule 'alternate' "
            f"(got schedule {config.schedule!r})"
        )
    if not (math.isfinite(config.wrist_weight) and config.wrist_weight > 0):
        raise ValueError(f"TrainConfig.wrist_weight must be > 0 (got {config.wrist_weight!r})")
    if not (
        isinstance(config.velocity_weight, int | float)
        and math.isfinite(config.velocity_weight)
        and config.velocity_weight >= 0
    ):
        raise ValueError(f"TrainConfig.velocity_weight must be >= 0 (got {config.velocity_weight!r})")
    if not (
        isinstance(config.step_ramp, int | float)
        and math.isfinite(config.step_ramp)
        and -1.0 <= config.step_ramp <= 1.0
    ):
        raise ValueError(f"TrainConfig.step_ramp must be in [-1, 1] (got {config.step_ramp!r})")
    object.__setattr__(config, "velocity_weight", float(config.velocity_weight))
    object.__setattr__(config, "step_ramp", float(config.step_ramp))


def _check_data(config: TrainConfig) -> None:
    """Transition source, heading, tasks (canonical names) and the pot position."""
    if config.transitions not in TRANSITION_SOURCES:
        raise ValueError(
            f"TrainConfig.transitions must be one of {TRANSITION_SOURCES} (got {config.transitions!r})"
        )
    if config.heading not in HEADINGS:
        raise ValueError(f"TrainConfig.heading must be one of {HEADINGS} (got {config.heading!r})")
    if config.resample not in RESAMPLE_METHODS:
        raise ValueError(f"TrainConfig.resample must be one of {RESAMPLE_METHODS} (got {config.resample!r})")
    tasks = tuple(canonical_task(t) for t in config.tasks)
    if not tasks or len(set(tasks)) != len(tasks):
        raise ValueError(f"TrainConfig.tasks must be distinct tasks of {TASK_NAMES} (got {config.tasks!r})")
    object.__setattr__(config, "tasks", tasks)
    if config.pot_position_m is not None:
        object.__setattr__(config, "pot_position_m", tuple(float(v) for v in config.pot_position_m))


def _resolve_model(architecture: str, model: Any) -> Any:
    """``model`` as an instance of ``architecture``'s registered config class (None: its defaults)."""
    if architecture not in architecture_names():
        raise ValueError(
            f"TrainConfig.architecture must be one of {architecture_names()} (got {architecture!r})"
        )
    try:
        arch = get_architecture(architecture)
    except ValueError as err:
        raise ValueError(f"TrainConfig.{err}") from None
    if model is None:
        model = arch.config_cls()
    elif isinstance(model, Mapping):
        model = arch.config_from(dict(model))
    if not isinstance(model, arch.config_cls):
        raise ValueError(
            f"TrainConfig.model must be a {arch.config_cls.__name__} for architecture {architecture!r} "
            f"(got {model!r})"
        )
    for name in ("history", "horizon"):
        value = getattr(model, name, None)
        if not isinstance(value, int) or value < 1:
            raise ValueError(
                f"TrainConfig.model.{name}: {arch.config_cls.__name__} must have a positive int {name} "
                f"in frames (got {value!r})"
            )
    return model
