"""The reproduction's settings: the profile, the model family's names, real motion and the checks run first.

Everything here is decided before a stage runs: :class:`ReproduceProfile` (``quick`` or ``full``,
:data:`PROFILES`), the family's names (:data:`FAMILY`, :data:`CONTROLS`, ...), :class:`RealMotion`,
the planning evaluation of a profile (:func:`plan_config`) and the up-front checks of
``reproduce``'s arguments (a bad ``--set``, ``--base``, ``--alpha`` or source fails before any
work).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from manicast.sim.evaluate import PlanEvalConfig
from manicast.sim.rollout import ClosedLoopConfig

#: The trained family, in training order (Base first: the others start from it).
FAMILY: tuple[str, ...] = ("base", "scratch", "finetuned", "manicast-t", "manicast", "manicast-w")
#: The two controls: ManiCast with P_T replaced by a random subset of the same size, and with the
#: transition annotations shuffled; model name -> ``TrainConfig.transitions``. Both must show no gain.
CONTROLS: dict[str, str] = {"manicast-random": "random", "manicast-shuffled": "shuffled"}
#: The baselines of the planning table, in the paper's column order.
BASELINES: tuple[str, ...] = ("cur", "fut", "cvm", "worst")
#: Prefix of the models fine-tuned from a Base given with ``--base`` (``given:manicast``, ...).
GIVEN_PREFIX = "given:"
#: The recipes fine-tuned from a given Base (the family's fine-tunes).
GIVEN_FAMILY: tuple[str, ...] = ("finetuned", "manicast-t", "manicast", "manicast-w")


@dataclass(frozen=True)
class ReproduceProfile:
    """The scale of a reproduction.

    Attributes:
        name: ``"quick"`` or ``"full"``.
        quick_data: generate the small data set (four short episodes per task: smoke runs only);
            False: the CoMaD-scale data set (61 episodes, the release's splits).
        corpus_hours: hours of generated single-person motion for pre-training.
        quick_train: use the training recipes' quick profile.
        num_particles: MPPI particles of the closed loops.
        segments: ``"events"`` (around each interaction) or ``"episode"`` (whole test episodes).
        jobs: parallel processes of training and of the closed loops (one torch thread each).
        seed: seed of the data, the training (first seed) and the MPC.
        seeds: training seeds of every learned model except Base (``seed, seed + 1, ...``); Base is
            trained once (seed ``seed``) and every fine-tune starts from it.
        controls: train the two controls (:data:`CONTROLS`) with every seed.
        bootstrap: episode-bootstrap resamples of the intervals.
        animation_s: seconds of closed loop animated.
        epochs: training epochs of every recipe (None: the recipe's, quick or paper); for smoke runs.
        horizon: MPC horizon steps (30: the paper's).
        pre_s: closed-loop time before each interaction (``"events"`` segments), seconds.
        post_s: closed-loop time after it, seconds.
        table_window_s: table-setting time simulated per test episode (``"events"``), seconds.
        train_overrides: :class:`~manicast.forecast.training.TrainConfig` fields set on every training run
            (e.g. ``(("steps_per_epoch", 2),)`` for smoke runs); reported as deviations.
        plan_models: forecasters of the planning evaluation (None: the baselines and the family).
        settle_s: planner time before each closed loop's first recorded step, seconds.
        eval_stride: model frames between the test windows of the forecasting evaluation (1: every
            window, the paper's protocol).
        given_seeds: training seeds of the family fine-tuned from a Base given with ``--base`` (the
            first ``given_seeds`` of :attr:`train_seeds`; None: all of them). The quick profile uses 1:
            a given release Base is an STS-GCN, whose training steps cost several times those of the
            quick profile's residual MLP (the report's deviations give both measured times).
        given_plan: models of the given-Base family planned in closed loop beside ours (recipe names;
            ``"base"`` is the given Base itself; None: all of them).
        risk_models: forecasters calibrated and planned with risk bounds when ``reproduce`` is given
            levels (``--alpha``): some of ``cur``, ``cvm`` and the family (None: all of them; see
            :func:`risk_models`).
        risk_tasks: tasks planned at each level (table setting: the inflated capsules; stirring: the
            inflated trigger). Handover is not among the defaults: it has no forecast-driven trigger
            and, at the closed loop's default human-collision weight 0, no term the capsules enter.
        risk_split: split of the generated data the calibration uses (disjoint from ``test``).
        risk_score: the conformal score, ``"absolute"`` (the error in metres, one radius per step and
            point) or ``"normalized"`` (the error over a scale from the observed history; radii
            follow the partner's motion: :func:`manicast.forecast.conformal.calibrate`).
    """

    name: str
    quick_data: bool
    corpus_hours: float
    quick_train: bool
    num_particles: int
    segments: str
    jobs: int
    seed: int = 0
    seeds: int = 3
    controls: bool = True
    bootstrap: int = 2000
    animation_s: float = 12.0
    epochs: int | None = None
    horizon: int = 30
    pre_s: float = 2.5
    post_s: float = 2.5
    table_window_s: float = 10.0
    train_overrides: tuple[tuple[str, Any], ...] = ()
    plan_models: tuple[str, ...] | None = None
    settle_s: float = 1.0
    eval_stride: int = 1
    given_seeds: int | None = None
    given_plan: tuple[str, ...] | None = None
    risk_models: tuple[str, ...] | None = None
    risk_tasks: tuple[str, ...] = ("table_setting", "reactive_stirring")
    risk_split: str = "val"
    risk_score: str = "absolute"

    def __post_init__(self) -> None:
        for name in ("jobs", "seeds", "eval_stride"):
            if getattr(self, name) < 1:
                raise ValueError(f"ReproduceProfile.{name} must be >= 1 (got {getattr(self, name)!r})")
        if self.given_seeds is not None and not 1 <= self.given_seeds <= self.seeds:
            raise ValueError(
                f"ReproduceProfile.given_seeds must be in [1, seeds={self.seeds}] or None "
                f"(got {self.given_seeds!r})"
            )
        unknown = sorted(set(self.given_plan or ()) - {"base", *GIVEN_FAMILY})
        if unknown:
            raise ValueError(
                f"ReproduceProfile.given_plan: unknown model(s) {unknown}; expected some of "
                f"{('base', *GIVEN_FAMILY)}"
            )
        unknown = sorted(set(self.risk_models or ()) - {"cur", "cvm", *FAMILY})
        if unknown:
            raise ValueError(
                f"ReproduceProfile.risk_models: unknown model(s) {unknown}; expected some of "
                f"{('cur', 'cvm', *FAMILY)}"
            )
        from manicast.tasks.registry import TASK_SPECS

        bad_tasks = sorted(set(self.risk_tasks) - set(TASK_SPECS))
        if bad_tasks:
            raise ValueError(
                f"ReproduceProfile.risk_tasks: unknown task(s) {bad_tasks}; expected some of "
                f"{tuple(TASK_SPECS)}"
            )
        if self.risk_split not in ("train", "val"):
            raise ValueError(f"ReproduceProfile.risk_split must be train or val (got {self.risk_split!r})")
        if self.risk_score not in ("absolute", "normalized"):
            raise ValueError(
                f"ReproduceProfile.risk_score must be absolute or normalized (got {self.risk_score!r})"
            )
        if self.bootstrap < 0:
            raise ValueError(f"ReproduceProfile.bootstrap must be >= 0 (got {self.bootstrap!r})")

    @property
    def train_seeds(self) -> tuple[int, ...]:
        """The training seeds of the learned models (Base: the first only)."""
        return tuple(self.seed + k for k in range(self.seeds))

    @property
    def given_train_seeds(self) -> tuple[int, ...]:
        """The training seeds of the family fine-tuned from a given Base (a prefix of :attr:`train_seeds`)."""
        return self.train_seeds[: self.seeds if self.given_seeds is None else self.given_seeds]

    @property
    def given_planned(self) -> tuple[str, ...]:
        """Models of the given-Base family planned (``given:`` names), in family order."""
        chosen = ("base", *GIVEN_FAMILY) if self.given_plan is None else self.given_plan
        return tuple(GIVEN_PREFIX + m for m in ("base", *GIVEN_FAMILY) if m in chosen)

    def describe(self) -> str:
        """A sentence for the report."""
        data = "quick (4 short episodes per task)" if self.quick_data else "CoMaD-scale (61 episodes)"
        epochs = "quick" if self.quick_train else "paper"
        if self.epochs is not None:
            epochs = f"{self.epochs}-epoch"
        span = "segments around each interaction" if self.segments == "events" else "whole episodes"
        return (
            f"{self.name}: {data} data, {self.corpus_hours:g} h corpus, {epochs} training, "
            f"{self.seeds} training seed(s) ({', '.join(map(str, self.train_seeds))}; Base once), "
            f"{self.num_particles} MPPI particles, closed loops over {span}, {self.jobs} process(es), "
            f"seed {self.seed}."
        )


PROFILES: dict[str, ReproduceProfile] = {
    "quick": ReproduceProfile(
        "quick",
        False,
        0.3,
        True,
        128,
        "events",
        2,
        given_seeds=1,
        given_plan=("base", "finetuned", "manicast"),
        risk_models=("cur", "cvm", "finetuned", "manicast"),
    ),
    "full": ReproduceProfile("full", False, 1.0, False, 500, "episode", 2, animation_s=20.0),
}


@dataclass(frozen=True)
class RealMotion:
    """Real motion in a reproduction (``--corpus``, ``--with-generated``, ``--real-eval``).

    Attributes:
        corpus: data sources (BVH, CMU ASF/AMC, AMASS, ... as they come) Base is pre-trained on,
            instead of the generated corpus; empty: the generated corpus (the embedded default).
        with_generated: pre-train Base on ``corpus`` and the generated corpus together.
        evaluate: held-out real recordings for the report's real-motion section (per regime, per
            recording; CUR and CVM beside the family and, with ``--base``, the given family).
    """

    corpus: tuple[str, ...] = ()
    with_generated: bool = False
    evaluate: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.with_generated and not self.corpus:
            raise ValueError("--with-generated mixes the generated corpus into --corpus: give --corpus DIR")

    def check(self) -> None:
        """Refuse a source that does not exist or holds no readable format, before anything runs.

        Raises:
            DataError: naming the source.
        """
        from manicast.data.io import detect_format

        for source in (*self.corpus, *self.evaluate):
            detect_format(source)


def controls_supported() -> dict[str, bool]:
    """Whether the training code knows each control's ``transitions`` source."""
    from manicast.forecast.training import recipe_config

    out = {}
    for name, source in CONTROLS.items():
        try:
            recipe_config("manicast", transitions=source)
            out[name] = True
        except ValueError:
            out[name] = False
    return out


def checked_real(real: RealMotion | None) -> RealMotion:
    """``real`` (or none), its sources checked before anything runs."""
    real = real or RealMotion()
    real.check()
    return real


def plan_config(profile: ReproduceProfile, overrides: Sequence[str] = ()) -> PlanEvalConfig:
    """The planning evaluation of ``profile``, with ``KEY=VALUE`` closed-loop ``overrides`` applied last.

    Args:
        profile: its particles, horizon, seed and settle time set the closed loop.
        overrides: dotted fields of :class:`~manicast.sim.rollout.ClosedLoopConfig`
            (:func:`manicast.config_overrides.apply_overrides`), e.g. ``mpc.mppi.num_particles=64``.

    Raises:
        ValueError: for an unknown key or a bad value (named).
    """
    from manicast.config_overrides import apply_overrides, apply_values

    closed_loop = apply_values(
        ClosedLoopConfig(settle_s=profile.settle_s),
        {
            "mpc.mppi.num_particles": profile.num_particles,
            "mpc.mppi.horizon": profile.horizon,
            "mpc.mppi.seed": profile.seed,
        },
    )
    return PlanEvalConfig(
        closed_loop=apply_overrides(closed_loop, overrides),
        segments=profile.segments,
        jobs=profile.jobs,
        pre_s=profile.pre_s,
        post_s=profile.post_s,
        table_window_s=profile.table_window_s,
    )


def check_base(base: str | Path) -> None:
    """Refuse a ``--base`` that is no file or no readable manicast checkpoint, before anything runs.

    Raises:
        ValueError: if ``base`` is no file, or (from :func:`read_metadata`) no manicast checkpoint.
    """
    if not Path(base).is_file():
        raise ValueError(f"--base: {base}: no such checkpoint file")
    from manicast.forecast.checkpoint import read_metadata

    read_metadata(base)  # fail now, not after the data and Base: a raw release file is refused here


def check_alphas(alphas: Sequence[float], adaptive: bool) -> tuple[float, ...]:
    """The levels of ``reproduce(alphas=...)``, checked before anything runs (empty: off).

    Raises:
        ValueError: for a level outside (0, 1), or ``adaptive`` without levels.
    """
    from manicast.forecast.conformal import parse_alphas

    if not alphas:
        if adaptive:
            raise ValueError("reproduce: adaptive=True (--adaptive) needs levels (--alpha)")
        return ()
    return parse_alphas(alphas)
