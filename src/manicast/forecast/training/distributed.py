"""The distributed context of a run: one process, or one rank of ``torchrun``.

When ``WORLD_SIZE > 1`` in the environment (``torchrun --nproc_per_node N``) the same call trains with
``DistributedDataParallel`` (gloo on CPU, NCCL on GPU): every rank takes its slice of each global
batch, gradients are averaged, BatchNorm statistics are per rank within a step and follow rank 0
between steps and at the end of each epoch (:func:`sync_buffers`), and only rank 0 writes files.
Validation is sharded and summed across ranks (:func:`all_sum`). With one process every helper here
is the identity.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import torch
import torch.distributed as dist
from torch import nn

from manicast.device import parse_device


@dataclass(frozen=True)
class DistContext:
    """This process's place in the run.

    Attributes:
        rank: this process's rank (0 without DDP).
        world_size: number of processes.
        device: where this rank trains.
        owns_group: this call created the process group (and destroys it at the end).
    """

    rank: int = 0
    world_size: int = 1
    device: torch.device = torch.device("cpu")
    owns_group: bool = False

    @property
    def is_main(self) -> bool:
        """Rank 0: the one process that writes files and logs."""
        return self.rank == 0


def setup_distributed(device_pref: str) -> DistContext:
    """The context from the environment (``WORLD_SIZE``, ``RANK``, ``LOCAL_RANK``), joining DDP if set.

    Args:
        device_pref: ``"auto"`` (CUDA when present), ``"cpu"``, ``"cuda"`` or ``"cuda:N"``
            (:mod:`manicast.device`).

    Raises:
        DeviceError: a CUDA device was asked for and this machine does not have it.
    """
    world = int(os.environ.get("WORLD_SIZE", "1"))
    spec = parse_device(device_pref).check_available()
    use_cuda = spec.uses_cuda
    if world <= 1:
        return DistContext(device=spec.resolve())
    rank = int(os.environ["RANK"])
    local_rank = int(os.environ.get("LOCAL_RANK", rank))
    owns = not dist.is_initialized()
    if owns:
        dist.init_process_group(backend="nccl" if use_cuda else "gloo")
    if use_cuda:
        torch.cuda.set_device(local_rank)
    return DistContext(
        rank=rank,
        world_size=world,
        device=torch.device(f"cuda:{local_rank}" if use_cuda else "cpu"),
        owns_group=owns,
    )


def all_sum(values: list[float], ctx: DistContext) -> list[float]:
    """``values`` summed over ranks (float64)."""
    if ctx.world_size == 1:
        return values
    tensor = torch.tensor(values, dtype=torch.float64, device=ctx.device)
    dist.all_reduce(tensor, op=dist.ReduceOp.SUM)
    return tensor.tolist()


def sync_buffers(model: nn.Module, ctx: DistContext) -> None:
    """Rank 0's buffers (BatchNorm running statistics) on every rank.

    DDP broadcasts them at the start of each forward, but the last training forward of an epoch then
    updates them locally; validation and checkpoints need the same model on every rank.
    """
    if ctx.world_size == 1:
        return
    for buffer in model.buffers():
        dist.broadcast(buffer, src=0)


def broadcast_object(value: Any, ctx: DistContext) -> Any:
    """Rank 0's ``value`` (any picklable object) on every rank."""
    if ctx.world_size == 1:
        return value
    box = [value]
    dist.broadcast_object_list(box, src=0)
    return box[0]


def wrap_for_ddp(model: nn.Module, ctx: DistContext) -> nn.Module:
    """``model`` itself with one process, else its ``DistributedDataParallel`` wrapper."""
    if ctx.world_size == 1:
        return model
    device = ctx.device
    return nn.parallel.DistributedDataParallel(
        model, device_ids=[device.index] if device.type == "cuda" else None
    )
