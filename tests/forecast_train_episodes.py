"""Small deterministic episodes for the training tests (not a test module: no ``test_`` prefix).

Each person is a rigid upper body at a random place whose arms swing forward and back at their own
frequency; an annotated window marks a faster reach. Enough structure for a forecaster to learn from in
a few steps, small enough for tests.
"""

from __future__ import annotations

import numpy as np

from manicast.data.episode import Episode, PersonTrack, TransitionWindow
from manicast.forecast.stsgcn import STSGCNConfig
from manicast.skeleton import REQUIRED_JOINTS

#: A tiny STS-GCN (same code as the paper's, fewer channels and layers) so tests train in seconds.
TINY_MODEL = STSGCNConfig(channels=(3, 8, 3), tcn_layers=2)

# Rest pose relative to the pelvis (x forward, y left, z up), metres, in REQUIRED_JOINTS order.
_REST = np.array(
    [
        [0.0, 0.0, 0.55],  # BackTop
        [0.0, 0.18, 0.50],  # LShoulderBack
        [0.0, -0.18, 0.50],  # RShoulderBack
        [0.05, 0.30, 0.25],  # LElbowOut
        [0.05, -0.30, 0.25],  # RElbowOut
        [0.20, 0.30, 0.10],  # LWristOut
        [0.20, -0.30, 0.10],  # RWristOut
        [0.0, 0.10, 0.0],  # WaistLBack
    ],
    dtype=np.float32,
)


def make_episode(
    seed: int,
    seconds: float = 12.0,
    task: str | None = "handover",
    split: str | None = None,
    persons: tuple[str, ...] = ("A", "B"),
    transitions: tuple[tuple[float, float], ...] = ((3.0, 8.0),),
    reaching_person: str | None = None,
) -> Episode:
    """One 120 Hz episode of swinging arms (world frame, metres)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * 120)) / 120.0
    tracks = {}
    for person in persons:
        frequency, phase = rng.uniform(0.3, 0.8), rng.uniform(0.0, 2 * np.pi)
        swing = np.sin(2 * np.pi * frequency * t + phase)
        for start, end in transitions:  # a faster, larger reach inside the annotated windows
            inside = (t >= start) & (t <= end)
            swing[inside] = 2.0 * np.sin(2 * np.pi * 2 * frequency * t[inside] + phase)
        pos = np.broadcast_to(_REST, (t.size, len(REQUIRED_JOINTS), 3)).copy()
        pos[:, 5:7, 0] += 0.2 * swing[:, None]
        pos[:, 3:5, 0] += 0.1 * swing[:, None]
        pos[:, :, :2] += rng.uniform(-1.0, 1.0, size=2)
        pos[:, :, 2] += 1.0
        tracks[person] = PersonTrack.from_positions(pos)
    return Episode(
        persons=tracks,
        joint_names=REQUIRED_JOINTS,
        rate_hz=120.0,
        task=task,
        name=f"{task or 'corpus'}_{seed}",
        transitions=[TransitionWindow(a, b) for a, b in transitions],
        reaching_person=reaching_person,
        metadata={} if split is None else {"split": split},
    )


def comad_episodes(task: str = "handover", first_seed: int = 0, **kwargs) -> list[Episode]:
    """Three train, one val and one test episode of a task."""
    splits = ("train", "train", "train", "val", "test")
    return [make_episode(first_seed + k, task=task, split=s, **kwargs) for k, s in enumerate(splits)]


def corpus_episodes(count: int = 5, first_seed: int = 100) -> list[Episode]:
    """One-person, task-free episodes without splits (split 8:1:1 by the trainer)."""
    return [make_episode(first_seed + k, task=None, persons=("P",), transitions=()) for k in range(count)]
