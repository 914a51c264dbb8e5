"""Forecasters: one interface, history ``(B, 10, J, 3)`` -> future ``(B, 25, J, 3)`` in metres.

* :mod:`~manicast.forecast.protocol`: the :class:`Forecaster` protocol and :class:`WorldForecaster`.
* :mod:`~manicast.forecast.stsgcn`: the STS-GCN network (:class:`STSGCN`, :class:`STSGCNConfig`).
* :mod:`~manicast.forecast.baselines`: CUR, CVM, FUT (oracle), WORST (arm-length spheres).
* :mod:`~manicast.forecast.inference`: trained networks as forecasters, eager or fast (ONNX Runtime).
* :mod:`~manicast.forecast.registry`: forecasters by name or checkpoint file.
* :mod:`~manicast.forecast.ensemble`: the mean forecast of several (a deep ensemble), with its spread.
* :mod:`~manicast.forecast.metrics` and :mod:`~manicast.forecast.evaluate`: the paper's Table 1.
* :mod:`~manicast.forecast.checkpoint` and :mod:`~manicast.forecast.training`: training recipes.
"""

from manicast.conventions import HISTORY_FRAMES, HORIZON_FRAMES
from manicast.forecast.baselines import (
    ConstantVelocity,
    CurrentPose,
    RecordedFuture,
    WorstCase,
    worst_case_spheres,
)
from manicast.forecast.ensemble import EnsembleForecast, EnsembleForecaster, load_ensemble
from manicast.forecast.inference import FastForecaster, ModelForecaster
from manicast.forecast.protocol import Forecaster, WorldForecaster
from manicast.forecast.registry import forecaster_names, load_forecaster, make_forecaster, register_forecaster
from manicast.forecast.stsgcn import STSGCN, STSGCNConfig, count_parameters

__all__ = [
    "HISTORY_FRAMES",
    "HORIZON_FRAMES",
    "STSGCN",
    "ConstantVelocity",
    "CurrentPose",
    "EnsembleForecast",
    "EnsembleForecaster",
    "FastForecaster",
    "Forecaster",
    "ModelForecaster",
    "RecordedFuture",
    "STSGCNConfig",
    "WorldForecaster",
    "WorstCase",
    "count_parameters",
    "forecaster_names",
    "load_ensemble",
    "load_forecaster",
    "make_forecaster",
    "register_forecaster",
    "worst_case_spheres",
]
