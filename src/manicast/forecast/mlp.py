"""A small residual MLP forecaster: the quick profile's model (not in the paper).

The history ``(B, T_hist, J, 3)`` is taken relative to its last observed frame, flattened to
``T_hist * J * 3`` numbers (210 for 10 frames of 7 joints) and mapped by an MLP (``layers`` hidden
layers of ``hidden`` units, GELU) to ``T_fut * J * 3`` offsets (525), which are added to the last
observed pose. The output layer starts at zero, so a fresh network forecasts exactly CUR (the
current pose held), and training only has to learn the motion.

Why: on a budget of a few hundred optimizer steps (the quick profile, one CPU core) the residual
STS-GCN barely leaves CUR, and its eval-mode BatchNorm statistics lag its train mode; this MLP has
no normalisation layers (train and eval mode compute the same function when ``dropout`` is 0) and
learns a useful forecaster in the same number of steps. The paper's STS-GCN
(:mod:`manicast.forecast.stsgcn`) stays the default of full runs and the release checkpoints.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import torch
from torch import nn

from manicast.forecast.stsgcn import check_history_shape


@dataclass(frozen=True)
class MLPConfig:
    """Architecture of the residual MLP (defaults: the quick profile's).

    Attributes:
        joints: joints ``J`` per pose (7 upper-body joints).
        history: observed frames ``T_hist`` (10 = 0.4 s at 25 Hz).
        horizon: forecast frames ``T_fut`` (25 = 1 s at 25 Hz).
        hidden: units of each hidden layer.
        layers: hidden layers (each ``Linear`` then GELU); the output ``Linear`` comes after them.
        dropout: dropout after each hidden layer, in ``[0, 1)``.
        pose_input: also feed the last observed pose itself (waist-relative, ``J * 3`` more inputs),
            not only the history's offsets from it, so the network can tell a raised arm from a
            lowered one (motion that returns towards a rest pose). Off: the offsets alone (a
            translation-invariant forecaster).
        waist_input: also feed the waist's own history (``(T_hist, 3)`` in the same local frame,
            :attr:`manicast.data.windows.WindowSet.waist`; ``T_hist * 3`` more inputs), so the network
            can tell a body that travels from a torso that leans or limbs that swing about a waist
            that stays put. The forward pass then needs ``waist``. Off: the joints alone (the
            window is relative to the waist at the last observed frame only).
        per_frame_waist: with ``waist_input``, give the history's joints relative to the waist of
            their own frame (the body's shape over time) instead of relative to the last observed
            pose; the waist track carries the travel. Off: offsets from the last pose.
    """

    joints: int = 7
    history: int = 10
    horizon: int = 25
    hidden: int = 512
    layers: int = 2
    dropout: float = 0.0
    pose_input: bool = False
    waist_input: bool = False
    per_frame_waist: bool = False

    def __post_init__(self) -> None:
        for name in ("joints", "history", "horizon", "hidden", "layers"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"MLPConfig.{name} must be a positive int (got {value!r})")
        if not (isinstance(self.dropout, int | float) and 0.0 <= self.dropout < 1.0):
            raise ValueError(f"MLPConfig.dropout must be in [0, 1) (got {self.dropout!r})")
        if not isinstance(self.pose_input, bool):
            raise ValueError(f"MLPConfig.pose_input must be a bool (got {self.pose_input!r})")
        for name in ("waist_input", "per_frame_waist"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"MLPConfig.{name} must be a bool (got {getattr(self, name)!r})")
        if self.per_frame_waist and not self.waist_input:
            raise ValueError("MLPConfig.per_frame_waist needs waist_input=True (it reads the waist track)")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form, for checkpoints."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> MLPConfig:
        """Inverse of :meth:`to_dict`; unknown keys raise a ``ValueError`` naming them."""
        unknown = sorted(set(data) - set(cls.__dataclass_fields__))
        if unknown:
            raise ValueError(f"MLPConfig: unknown field(s) {unknown} in {data!r}")
        return cls(**data)


class ResidualMLP(nn.Module):
    """History ``(B, T_hist, J, 3)`` metres -> future ``(B, T_fut, J, 3)`` metres; starts as CUR.

    Positions are waist-relative metres (see :func:`manicast.data.windows.to_local`). With
    ``config.waist_input`` the forward pass also takes the waist's history ``(B, T_hist, 3)``
    (:attr:`needs_waist` is True).
    """

    def __init__(self, config: MLPConfig | None = None) -> None:
        super().__init__()
        self.config = config or MLPConfig()
        c = self.config
        width_in = (c.history + (1 if c.pose_input else 0)) * c.joints * 3 + (
            c.history * 3 if c.waist_input else 0
        )
        blocks: list[nn.Module] = []
        for k in range(c.layers):
            blocks += [nn.Linear(width_in if k == 0 else c.hidden, c.hidden), nn.GELU()]
            if c.dropout > 0:
                blocks.append(nn.Dropout(c.dropout))
        self.hidden = nn.Sequential(*blocks)
        self.output = nn.Linear(c.hidden, c.horizon * c.joints * 3)
        nn.init.zeros_(self.output.weight)  # a fresh network forecasts the last observed pose (CUR)
        nn.init.zeros_(self.output.bias)

    @property
    def needs_waist(self) -> bool:
        """Whether :meth:`forward` needs the waist's history (``config.waist_input``)."""
        return self.config.waist_input

    def forward(self, history: torch.Tensor, waist: torch.Tensor | None = None) -> torch.Tensor:
        """Forecast the future.

        Args:
            history: ``(B, T_hist, J, 3)`` observed positions in metres.
            waist: ``(B, T_hist, 3)`` the waist's observed positions in metres, same frame; needed
                when ``config.waist_input`` is on, ignored otherwise.

        Returns:
            ``(B, T_fut, J, 3)`` forecast positions in metres.

        Raises:
            ValueError: a wrong history shape, or a missing or misshapen ``waist`` when it is needed.
        """
        c = self.config
        check_history_shape(history, c.history, c.joints, "ResidualMLP")
        last = history[:, -1:]  # (B, 1, J, 3)
        if c.per_frame_waist:
            features = (history - _checked_waist(waist, history)[:, :, None, :]).flatten(1)
        else:
            features = (history - last).flatten(1)  # (B, T_hist * J * 3)
        if c.waist_input:
            features = torch.cat([features, _checked_waist(waist, history).flatten(1)], dim=1)
        if c.pose_input:
            features = torch.cat([features, last.flatten(1)], dim=1)  # (B, (T_hist + 1) * J * 3)
        offsets = self.output(self.hidden(features))  # (B, T_fut * J * 3)
        return offsets.reshape(-1, c.horizon, c.joints, 3) + last


def _checked_waist(waist: torch.Tensor | None, history: torch.Tensor) -> torch.Tensor:
    """``waist`` after checking it is the ``(B, T_hist, 3)`` waist track of ``history``."""
    if waist is None:
        raise ValueError(
            "ResidualMLP: config.waist_input is on, so forward needs waist, the (B, T_hist, 3) waist "
            "history in metres (WindowSet.waist)"
        )
    expected = (history.shape[0], history.shape[1], 3)
    if tuple(waist.shape) != expected:
        raise ValueError(f"ResidualMLP: waist must be {expected} metres (got shape {tuple(waist.shape)})")
    return waist
