"""``manicast reproduce``: the paper's tables and figures from a fresh install, in one command.

The pipeline, every stage timed and its outputs kept under ``OUT``::

    OUT/data/comad/        1. generated CoMaD-format episodes (the three tasks, release layout)
    OUT/data/corpus/          and a single-person motion corpus (the role AMASS plays)
    OUT/runs/<recipe>/     2. the model family: Base (corpus), Scratch, then FineTuned, ManiCast-T,
                              ManiCast, ManiCast-W fine-tuned from Base (CoMaD train split)
    OUT/forecast/          3. forecasting metrics on the test split (Table 1 layout, horizon plot)
    OUT/plan/<task>/       4. closed-loop planning of every forecaster on the test episodes of each
                              task (Table 2 layout), recordings included
    OUT/conformal/         with levels (``--alpha``, off by default): calibrations on ``val``,
                              closed loops at each level (:func:`run_conformal`, issue 14)
    OUT/figures/           5. Fig. 3-5 style figures, a table-setting distance plot, a GIF
    OUT/report.md             the report: every number in it comes from this run
    OUT/config.json           the resolved settings: profile, the whole closed-loop config, overrides
    OUT/stages/<stage>.json   each stage's record (what it made), read back by ``--from``

One module per stage, each with one entry function whose record
(:mod:`~manicast.reproduce.records`) is written to ``OUT/stages/``: :mod:`~manicast.reproduce.data`
(``run_data``), :mod:`~manicast.reproduce.train` (``run_train``), :mod:`~manicast.reproduce.forecast`
(``run_forecast``), :mod:`~manicast.reproduce.plan` (``run_plan``), :mod:`~manicast.reproduce.risk`
(``run_risk``, the conformal stage), :mod:`~manicast.reproduce.figures` (``run_figures``),
:mod:`~manicast.reproduce.report` (``run_report``); :mod:`~manicast.reproduce.pipeline` runs them in
order, or reruns from one (``reproduce(..., start="plan")``, ``manicast reproduce --from plan --out
OUT``: the data, the checkpoints and the forecasting evaluation are read back, the rest is
recomputed and the report says so). :mod:`~manicast.reproduce.profile` holds the settings.
``docs/reproduce.md`` lists each stage's files.

Profiles: ``quick`` (CoMaD-scale generated data: 61 episodes; a 0.3 h corpus; the training
recipes' quick step budgets; every learned model but Base trained with 3 seeds and pooled; the two
ManiCast controls; 128 MPPI particles; closed loops around each interaction with the models of the
first seed; two processes of one torch thread each; with ``--alpha``, CUR, CVM, FineTuned and
ManiCast calibrated and planned at each level) is sized for 20 minutes on 2 idle cores;
``full`` uses the paper's settings (50 + 50 epochs, 500 particles, whole test episodes; 3 seeds)
and takes hours on a CPU. Both write ``OUT/results.json`` (see :mod:`manicast.report.results`).

With ``base`` (``--base CKPT``) the four fine-tunes are also trained from that Base (models
``given:<recipe>``, under ``OUT/runs/given-base/``) and compared with ours on every forecasting
table, in the paired comparisons and in the planning tables. The quick profile trains that family
with the first seed only and plans its Base, FineTuned and ManiCast (``given_seeds``,
``given_plan``): a release Base is an STS-GCN, several times slower per training step than the quick
profile's residual MLP, and this keeps ``--quick --base`` within the quick budget.
"""

from manicast.reproduce.pipeline import ReproduceResult, reproduce
from manicast.reproduce.profile import (
    BASELINES,
    CONTROLS,
    FAMILY,
    GIVEN_FAMILY,
    GIVEN_PREFIX,
    PROFILES,
    RealMotion,
    ReproduceProfile,
    controls_supported,
    plan_config,
)
from manicast.reproduce.records import STAGES, RunInputs
from manicast.reproduce.report import data_table
from manicast.reproduce.risk import (
    COVERAGE_LEVELS,
    ConformalRun,
    _calibrate_models,
    _coverage,
    risk_models,
    risk_plan_config,
    run_conformal,
    setting_key,
)
from manicast.reproduce.train import TrainJob, training_jobs

__all__ = [
    "BASELINES",
    "CONTROLS",
    "COVERAGE_LEVELS",
    "FAMILY",
    "GIVEN_FAMILY",
    "GIVEN_PREFIX",
    "PROFILES",
    "STAGES",
    "ConformalRun",
    "RealMotion",
    "ReproduceProfile",
    "ReproduceResult",
    "RunInputs",
    "TrainJob",
    "_calibrate_models",
    "_coverage",
    "controls_supported",
    "data_table",
    "plan_config",
    "reproduce",
    "risk_models",
    "risk_plan_config",
    "run_conformal",
    "setting_key",
    "training_jobs",
]
