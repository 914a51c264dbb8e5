"""Data helpers of ``real_motion_transfer.py``: Bandai Namco BVH and CMU ASF/AMC as episodes, windows
with the waist's travel, per-regime per-horizon errors.

Bandai Namco BVH (the Research Motion Dataset 1 and 2): 30 fps, centimetres, y up, one retargeted
skeleton for all files. Every joint carries 6 channels, and a joint's position channels hold its whole
local translation (they *replace* the ``OFFSET``; read as ``OFFSET +`` channels, every bone would be
twice its length), so the reader here zeroes the offsets of joints that have position channels. Joint
map, following the CMU BVH choice of :mod:`manicast.data.bvh` (a joint's position is the start of its
bone): shoulder = ``UpperArm_*``, elbow = ``LowerArm_*``, wrist = ``Hand_*``, BackTop = ``Neck`` (the end
of the chest, as CMU's ``Neck``), waist = ``Hips``, Head = ``Head``. The JSON beside each BVH holds only
``content`` and ``style`` ids: it names no actor, and every file has the same skeleton offsets, so
actors cannot be told apart.
"""

from __future__ import annotations

import dataclasses
import hashlib
import pickle
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from manicast.data.bvh import POSITION_CHANNELS, bvh_forward_kinematics, parse_bvh
from manicast.data.episode import Episode, PersonTrack
from manicast.data.rotations import up_axis_rotation
from manicast.data.windows import WindowConfig, WindowSet, make_window_set
from manicast.data.windows import resample_linear as windows_resample_linear
from manicast.skeleton import FORECAST_JOINTS, WAIST_JOINT

BANDAI_JOINTS: dict[str, str] = {
    "BackTop": "Neck",
    "LShoulderBack": "UpperArm_L",
    "RShoulderBack": "UpperArm_R",
    "LElbowOut": "LowerArm_L",
    "RElbowOut": "LowerArm_R",
    "LWristOut": "Hand_L",
    "RWristOut": "Hand_R",
    "WaistLBack": "Hips",
    "Head": "Head",
}
#: Horizons reported (model frames at 25 Hz, 1-based): 40 ms, 120 ms, 280 ms, 520 ms, 1 s.
HORIZON_FRAMES = (1, 3, 7, 13, 25)


def read_bandai_bvh(path: Path) -> Episode:
    """One Bandai Namco BVH file as an episode (metres, z up, 30 Hz); see the module docstring."""
    bvh = parse_bvh(path)
    joints = tuple(
        dataclasses.replace(j, offset=np.zeros(3)) if set(POSITION_CHANNELS) & set(j.channels) else j
        for j in bvh.joints
    )
    bvh = dataclasses.replace(bvh, joints=joints)
    index = {j.name: i for i, j in enumerate(bvh.joints)}
    names = tuple(BANDAI_JOINTS)
    positions = bvh_forward_kinematics(bvh)[:, [index[BANDAI_JOINTS[n]] for n in names]]
    positions = (positions * 0.01) @ up_axis_rotation("y").T
    return Episode(
        persons={"subject": PersonTrack.from_positions(positions)},
        joint_names=names,
        rate_hz=round(1.0 / bvh.frame_time_s),
        name=path.stem,
        source=str(path),
        metadata={"format": "bvh", "corpus": path.parents[1].name},
    )


def read_bandai(directory: Path, cache_dir: Path | None = None) -> list[Episode]:
    """Every BVH under ``directory`` (sorted by name); cached as a pickle under ``cache_dir`` if given."""
    files = sorted(Path(directory).rglob("*.bvh"))
    if not files:
        raise FileNotFoundError(f"{directory}: no .bvh files")
    key = hashlib.blake2b(
        repr([(f.name, f.stat().st_size) for f in files]).encode(), digest_size=8
    ).hexdigest()
    cached = None if cache_dir is None else Path(cache_dir) / f"bandai-{key}.pkl"
    if cached is not None and cached.exists():
        with cached.open("rb") as fh:
            return pickle.load(fh)  # noqa: S301 - our own cache file
    episodes = [read_bandai_bvh(f) for f in files]
    if cached is not None:
        cached.parent.mkdir(parents=True, exist_ok=True)
        with cached.open("wb") as fh:
            pickle.dump(episodes, fh)
    return episodes


def content_of(episode: Episode) -> str:
    """Bandai content from the file name ``dataset-N_{content}_{style}_{id}``; CMU: the trial name."""
    parts = episode.name.split("_")
    return parts[1] if episode.name.startswith("dataset-") and len(parts) >= 4 else episode.name


@dataclasses.dataclass
class EvalWindows:
    """Windows of held-out episodes and each window's waist speed.

    Attributes:
        windows: the model's windows (7 forecast joints, local frame).
        waist_speed_mps: ``(N,)`` horizontal distance the waist travels from the first observed frame
            to the last future frame, divided by that time (1.36 s), m/s.
        content: ``(N,)`` the episode's content (Bandai) or trial name (CMU).
    """

    windows: WindowSet
    waist_speed_mps: np.ndarray
    content: np.ndarray


def eval_windows(episodes: Sequence[Episode], heading: str, stride: int = 1) -> EvalWindows:
    """Stride-``stride`` windows of ``episodes`` with their waist speeds."""
    config = WindowConfig(heading=heading, stride=stride, joints=(*FORECAST_JOINTS, WAIST_JOINT))
    both = make_window_set(episodes, config)
    waist = np.concatenate([both.history[:, :1, -1], both.future[:, -1:, -1]], axis=1)  # (N, 2, 3)
    span_s = (config.history + config.horizon - 1) / config.model_rate_hz
    speed = np.linalg.norm(waist[:, 1, :2] - waist[:, 0, :2], axis=-1) / span_s
    plain = dataclasses.replace(
        both,
        history=np.ascontiguousarray(both.history[:, :, :-1]),
        future=np.ascontiguousarray(both.future[:, :, :-1]),
        config=dataclasses.replace(config, joints=FORECAST_JOINTS),
    )
    contents = np.array([content_of(episodes[i]) for i in both.episode]) if len(both) else np.array([])
    return EvalWindows(windows=plain, waist_speed_mps=speed, content=contents)


def horizon_errors_mm(pred: np.ndarray, future: np.ndarray) -> np.ndarray:
    """``(N, T_fut)`` all-joints error (mean over joints of the L2 distance) in mm."""
    return np.linalg.norm(pred - future, axis=-1).mean(axis=-1) * 1000.0


def resample_linear(episode: Episode, rate_hz: float = 25.0) -> Episode:
    """The episode at ``rate_hz`` by linear interpolation between its frames (no missing joints).

    :func:`manicast.data.windows.resample_indices` takes the nearest frame: 30 fps -> 25 Hz then steps
    33 or 67 ms where the model assumes 40 ms. The interpolation is the library's
    (:func:`manicast.data.windows.resample_linear`, ``WindowConfig.resample="linear"``).
    """
    persons = {}
    for name, track in episode.persons.items():
        if track.missing.any():
            raise ValueError(f"{episode.source}: resample_linear needs complete tracks")
        positions, _, _ = windows_resample_linear(track.positions, track.missing, episode.rate_hz, rate_hz)
        persons[name] = PersonTrack.from_positions(positions)
    return dataclasses.replace(episode, persons=persons, rate_hz=rate_hz)
