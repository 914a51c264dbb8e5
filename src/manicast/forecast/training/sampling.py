"""Which training windows each step sees: the mixture ``Q`` in one stream, or the release's alternation.

See :mod:`~manicast.forecast.training.config` (*Schedules*) for why ManiCast alternates a ``P`` step
and a ``P_T`` step and the other recipes draw from one stream.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import torch

from manicast.data.windows import AlternatingTransitionSampler, TransitionMixtureSampler
from manicast.forecast.training.config import TrainConfig

Sampler = TransitionMixtureSampler | AlternatingTransitionSampler
#: The streams a batch may come from: ``P``, ``P_T``, or a batch mixing both.
STREAMS = ("all", "transition", "mixture")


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


def set_iterations(sampler: Sampler, iterations: int) -> None:
    """Make the sampler's next epoch ``iterations`` long."""
    if isinstance(sampler, AlternatingTransitionSampler):
        sampler.num_iterations = iterations
    else:
        sampler.num_batches = iterations


def stream_of(sampler: Sampler, step: int) -> str:
    """The stream (one of :data:`STREAMS`) that the epoch's ``step``-th batch comes from."""
    if isinstance(sampler, AlternatingTransitionSampler):
        return sampler.source(step)
    if sampler.n_transition == 0:
        return "all"
    return "transition" if sampler.n_all == 0 else "mixture"


def index_batches(sampler: Sampler, device: torch.device) -> Iterator[torch.Tensor]:
    """The epoch's batches as ``(B,)`` int64 window indices on ``device``."""
    for idx in sampler:
        yield torch.from_numpy(idx).to(device)
