"""Forecasters: one interface, history ``(B, 10, J, 3)`` -> future ``(B, 25, J, 3)`` in metres.

* :mod:`~manicast.forecast.protocol`: the :class:`Forecaster` protocol and :class:`WorldForecaster`.
* :mod:`~manicast.forecast.stsgcn`: the STS-GCN network (:class:`STSGCN`, :class:`STSGCNConfig`).
"""

from manicast.forecast.protocol import HISTORY_FRAMES, HORIZON_FRAMES, Forecaster, WorldForecaster
from manicast.forecast.stsgcn import STSGCN, STSGCNConfig, count_parameters

__all__ = [
    "HISTORY_FRAMES",
    "HORIZON_FRAMES",
    "STSGCN",
    "Forecaster",
    "STSGCNConfig",
    "WorldForecaster",
    "count_parameters",
]
