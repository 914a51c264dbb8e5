"""manicast: cost-aware human motion forecasting and MPC for close-proximity collaboration.

The package follows the data flow of the ManiCast paper (CoRL 2023): motion sources are read into
one :class:`~manicast.data.Episode` type, cut into 25 Hz windows, forecast by any
:class:`Forecaster`, and consumed by a sampling-based MPC that plans a Franka Research 3 arm.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
