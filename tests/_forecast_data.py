"""Small deterministic episodes for the forecast tests (120 Hz, the 7 forecast joints + waist)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from manicast.data.episode import Episode, PersonTrack, TransitionWindow
from manicast.skeleton import REQUIRED_JOINTS

#: A standing pose: BackTop, L/R shoulder, L/R elbow, L/R wrist, waist (metres, z up, facing +x).
STANDING = np.array(
    [
        [0.0, 0.0, 1.45],
        [-0.05, 0.18, 1.40],
        [-0.05, -0.18, 1.40],
        [0.0, 0.22, 1.12],
        [0.0, -0.22, 1.12],
        [0.15, 0.22, 0.95],
        [0.15, -0.22, 0.95],
        [-0.08, 0.12, 1.0],
    ],
    dtype=np.float32,
)


def reaching_episode(
    seed: int, task: str = "handover", seconds: float = 8.0, split: str | None = None, name: str | None = None
) -> Episode:
    """One person who sways gently and reaches forward with the right wrist between 3 s and 5 s."""
    rng = np.random.default_rng(seed)
    frames = int(seconds * 120)
    t = np.arange(frames) / 120.0
    pos = np.repeat(STANDING[None], frames, axis=0).copy()
    sway = 0.03 * np.sin(2 * np.pi * 0.4 * t + seed)
    pos[:, :, 1] += sway[:, None]
    reach = np.clip((t - 3.0) / 0.8, 0, 1) - np.clip((t - 4.2) / 0.8, 0, 1)  # out and back
    pos[:, 6, 0] += 0.35 * reach
    pos[:, 4, 0] += 0.15 * reach
    pos += rng.normal(0, 0.002, size=pos.shape).astype(np.float32)
    pos[:, :, :2] += rng.uniform(-1, 1, size=2).astype(np.float32)
    metadata = {} if split is None else {"split": split}
    return Episode(
        persons={"alice": PersonTrack.from_positions(pos)},
        joint_names=REQUIRED_JOINTS,
        rate_hz=120.0,
        transitions=[TransitionWindow(2.5, 5.5)],
        task=task,
        name=name or f"{task}_{seed}",
        metadata=metadata,
    )


@pytest.fixture(autouse=True)
def one_torch_thread():
    """Run a test on one torch thread (small tensors; avoids thread contention on a busy machine)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
