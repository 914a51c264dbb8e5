"""Two CPU processes (gloo) train a few steps with DDP through the same ``train()`` call as one process."""

from __future__ import annotations

import os
import socket

import torch
import torch.multiprocessing as mp

from forecast_train_episodes import TINY_MODEL, comad_episodes
from manicast.forecast.checkpoint import load_checkpoint
from manicast.forecast.stsgcn import STSGCN
from manicast.forecast.training import read_log, recipe_config, train


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _worker(rank: int, world_size: int, port: int, out: str) -> None:
    # What torchrun sets for each process; train() initialises the process group from it.
    os.environ.update(
        {
            "RANK": str(rank),
            "LOCAL_RANK": str(rank),
            "WORLD_SIZE": str(world_size),
            "MASTER_ADDR": "127.0.0.1",
            "MASTER_PORT": str(port),
        }
    )
    torch.set_num_threads(1)
    config = recipe_config(
        "scratch",
        epochs=2,
        steps_per_epoch=3,
        batch_size=32,
        transition_fraction=0.5,
        schedule="alternate",  # exercise the per-rank slicing of both streams (P and P_T steps)
        model=TINY_MODEL,
        device="cpu",
    )
    result = train(config, comad_episodes(), os.path.join(out, "run"))
    torch.save(result.model.state_dict(), os.path.join(out, f"rank{rank}.pt"))
    torch.save(
        torch.tensor([result.best_epoch, result.best_val_loss_mm]), os.path.join(out, f"best{rank}.pt")
    )


def test_two_ranks_end_with_identical_weights(tmp_path):
    mp.spawn(_worker, args=(2, _free_port(), str(tmp_path)), nprocs=2, join=True)
    weights = [torch.load(tmp_path / f"rank{r}.pt", weights_only=True) for r in (0, 1)]
    assert weights[0].keys() == weights[1].keys()
    for key in weights[0]:
        assert torch.equal(weights[0][key], weights[1][key]), key
    # Both ranks agree on the (all-reduced) validation and so on the best epoch.
    assert torch.equal(
        torch.load(tmp_path / "best0.pt", weights_only=True),
        torch.load(tmp_path / "best1.pt", weights_only=True),
    )
    # Rank 0 alone wrote the run; its last checkpoint holds the final weights and says it ran on 2 ranks.
    run = tmp_path / "run"
    model, meta = load_checkpoint(run / "last.pt")
    assert meta.extra["world_size"] == 2
    for key, value in model.state_dict().items():
        assert torch.equal(value, weights[0][key]), key
    log = read_log(run / "log.csv")
    assert [row["epoch"] for row in log] == [0, 1]
    assert [row["steps"] for row in log] == [6, 12]  # 3 iterations of a P step and a P_T step per epoch
    # ...and training moved them away from the (seeded, shared) initial weights.
    torch.manual_seed(0)
    initial = STSGCN(TINY_MODEL).state_dict()
    assert any(not torch.equal(initial[k], weights[0][k]) for k in initial)
