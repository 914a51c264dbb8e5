"""Cut episodes into forecasting windows, the way the released CoMaD loader does.

Protocol (paper, Sec. 5 and appendix):

* **Resampling** 120 Hz -> 25 Hz with frame indices ``round(linspace(0, n - 1, round(n * 25 / 120)))``,
  as the released CoMaD loader does. That is true 25 Hz (a spacing of about 4.8 source frames); taking
  every 5th frame, as some of the release's evaluation scripts do, would be 24 Hz. We use the former
  by default (:func:`resample_indices`, ``resample="nearest"``). From 120 Hz the nearest frame is
  at most 4.2 ms off the 40 ms grid; from a 30 fps source (BVH corpora such as Bandai Namco's,
  LaFAN1, Mixamo) it steps 33 or 67 ms where the model assumes 40 ms. ``resample="linear"``
  interpolates the positions at exactly ``k / 25`` s instead (:func:`resample_linear`), as the
  live history does (:mod:`manicast.runtime.history`).
* **Windows** of ``history = 10`` observed + ``horizon = 25`` future frames (0.4 s in, 1 s out), sliding by
  ``stride`` model frames.
* **Local frame**: positions relative to the waist reference (``WaistLBack``) at the last observed frame.
  With ``heading="canonical"`` each window is also rotated about the vertical (z) so that the person faces
  +x at the last observed frame (left shoulder towards +y). The inverse transform is kept per window
  (``origin``, ``rotation``) so forecasts map back to the world frame. ``"none"`` is the paper's protocol.
* **Missing data**: a window whose joints or waist are missing in any of its frames is dropped and counted
  in :attr:`WindowSet.dropped_missing`.
* **Transition windows** as the released loader selects them: a window is a transition window when it lies
  inside ``[start - lead, end]`` of an annotated window (in model frames at 25 Hz, ``lead = history``
  frames before the annotated start), i.e. from 10 frames before the window starts to its end.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np

from manicast.conventions import MODEL_RATE_HZ
from manicast.data.episode import Episode
from manicast.errors import DataError
from manicast.skeleton import FORECAST_JOINTS, SHOULDER_INDICES, WAIST_JOINT

logger = logging.getLogger(__name__)

HEADINGS = ("none", "canonical")
#: How a recording is brought to the model rate: the release's nearest frames, or linear interpolation.
RESAMPLE_METHODS = ("nearest", "linear")


@dataclass(frozen=True)
class WindowConfig:
    """How episodes are cut into windows (defaults: the paper's protocol).

    Attributes:
        model_rate_hz: rate of the windows in Hz (25).
        history: observed frames per window, ``T_hist`` (10 = 0.4 s).
        horizon: future frames per window, ``T_fut`` (25 = 1 s).
        stride: step between consecutive windows, in model frames.
        heading: ``"none"`` (the paper) or ``"canonical"`` (rotate so the person faces +x).
        joints: joints of the window, in order (the 7 forecast joints).
        waist: the reference joint subtracted at the last observed frame.
        transition_lead: model frames before an annotated window's start that still count as
            transition; ``None`` means ``history`` (the released loader's choice).
        resample: ``"nearest"`` (the release's frame indices, :func:`resample_indices`) or
            ``"linear"`` (positions interpolated at exact model-frame times, :func:`resample_linear`).
    """

    model_rate_hz: float = MODEL_RATE_HZ
    history: int = 10
    horizon: int = 25
    stride: int = 1
    heading: str = "none"
    joints: tuple[str, ...] = FORECAST_JOINTS
    waist: str = WAIST_JOINT
    transition_lead: int | None = None
    resample: str = "nearest"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.model_rate_hz) and self.model_rate_hz > 0):
            raise ValueError(f"WindowConfig.model_rate_hz must be > 0 Hz (got {self.model_rate_hz!r})")
        for name in ("history", "horizon", "stride"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"WindowConfig.{name} must be a positive int (got {value!r})")
        if self.heading not in HEADINGS:
            raise ValueError(f"WindowConfig.heading must be one of {HEADINGS} (got {self.heading!r})")
        if self.resample not in RESAMPLE_METHODS:
            raise ValueError(
                f"WindowConfig.resample must be one of {RESAMPLE_METHODS} (got {self.resample!r})"
            )
        if self.transition_lead is not None and self.transition_lead < 0:
            raise ValueError(f"WindowConfig.transition_lead must be >= 0 (got {self.transition_lead!r})")
        if self.heading == "canonical" and not {"LShoulderBack", "RShoulderBack"} <= set(self.joints):
            raise ValueError("heading='canonical' needs LShoulderBack and RShoulderBack among the joints")

    @property
    def length(self) -> int:
        """Frames per window, ``history + horizon``."""
        return self.history + self.horizon

    @property
    def lead(self) -> int:
        """Model frames before an annotated start that count as transition."""
        return self.history if self.transition_lead is None else self.transition_lead


def resample_indices(num_frames: int, source_rate_hz: float, target_rate_hz: float) -> np.ndarray:
    """Source frame indices of a resampled sequence, as the released CoMaD loader computes them.

    Args:
        num_frames: frames of the source sequence.
        source_rate_hz: its rate in Hz (120 for CoMaD).
        target_rate_hz: the wanted rate in Hz (25).

    Returns:
        ``(round(num_frames * target / source),)`` int64 indices
        ``round(linspace(0, num_frames - 1, ...))`` (NumPy rounding, as the release).
    """
    if num_frames < 0:
        raise ValueError(f"num_frames must be >= 0 (got {num_frames})")
    if source_rate_hz <= 0 or target_rate_hz <= 0:
        raise ValueError(f"rates must be > 0 Hz (got {source_rate_hz}, {target_rate_hz})")
    count = int(round(num_frames * target_rate_hz / source_rate_hz))
    return np.round(np.linspace(0, max(num_frames - 1, 0), count)).astype(np.int64)


def resample_linear(
    positions: np.ndarray, missing: np.ndarray, source_rate_hz: float, target_rate_hz: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A recording at ``target_rate_hz`` by linear interpolation between its frames.

    Model frame ``k`` is at exactly ``k / target_rate_hz`` seconds, between the source frames around
    it; it is missing where a frame it takes weight from is missing (a frame that falls on a source
    frame takes only that one).

    Args:
        positions: ``(F, J, 3)`` metres at ``source_rate_hz``.
        missing: ``(F, J)`` bool, True where a joint was not seen.
        source_rate_hz: the recording's rate in Hz.
        target_rate_hz: the wanted rate in Hz (25).

    Returns:
        ``(positions (F', J, 3), missing (F', J), times (F',) s)`` with
        ``F' = floor((F - 1) * target / source) + 1`` frames (none for an empty recording).
    """
    if source_rate_hz <= 0 or target_rate_hz <= 0:
        raise ValueError(f"rates must be > 0 Hz (got {source_rate_hz}, {target_rate_hz})")
    n = positions.shape[0]
    if n == 0:
        return positions[:0], missing[:0], np.zeros(0)
    count = int(np.floor((n - 1) * target_rate_hz / source_rate_hz + 1e-9)) + 1
    times = np.arange(count, dtype=np.float64) / target_rate_hz
    source = times * source_rate_hz
    lower = np.clip(np.floor(source + 1e-9).astype(np.int64), 0, n - 1)
    upper = np.minimum(lower + 1, n - 1)
    frac = np.clip(source - lower, 0.0, 1.0)
    frac[frac < 1e-9] = 0.0
    takes_upper = frac > 0.0
    weight = frac[:, None, None]
    # A frame on a source frame copies it (a missing neighbour's NaN must not reach it as 0 * NaN).
    mixed = (1.0 - weight) * positions[lower] + weight * positions[upper]
    out = np.where(takes_upper[:, None, None], mixed, positions[lower]).astype(positions.dtype, copy=False)
    gone = missing[lower] | (missing[upper] & takes_upper[:, None])
    return out, gone, times


def heading_rotation(left_shoulder: np.ndarray, right_shoulder: np.ndarray) -> np.ndarray:
    """World-from-local rotations about z that make a person face +x in the local frame.

    Args:
        left_shoulder: ``(N, 3)`` world positions in metres.
        right_shoulder: ``(N, 3)`` world positions in metres.

    Returns:
        ``(N, 3, 3)`` float32 rotations ``R`` with ``world = local @ R.T + origin``. In the local frame the
        shoulder line (right to left) points along +y, so with z up the person faces +x.
    """
    v = np.asarray(left_shoulder, np.float64) - np.asarray(right_shoulder, np.float64)
    theta = np.arctan2(v[:, 1], v[:, 0])  # direction of right->left shoulder in the world
    yaw = theta - np.pi / 2.0  # world yaw of the local +x axis
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.zeros((v.shape[0], 3, 3), dtype=np.float64)
    rot[:, 0, 0], rot[:, 0, 1] = c, -s
    rot[:, 1, 0], rot[:, 1, 1] = s, c
    rot[:, 2, 2] = 1.0
    return rot.astype(np.float32)


def to_local(
    history_world: np.ndarray, waist_world: np.ndarray, heading: str = "none"
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Map observed world-frame histories to the local (waist-relative) frame.

    This is the transform used for every window and for online forecasting.

    Args:
        history_world: ``(B, T_hist, J, 3)`` world positions in metres of the forecast joints
            (joint order of :data:`~manicast.skeleton.FORECAST_JOINTS` when ``heading="canonical"``).
        waist_world: ``(B, 3)`` world position in metres of the waist at the last observed frame.
        heading: ``"none"`` or ``"canonical"``.

    Returns:
        ``(local, origin, rotation)``: ``(B, T_hist, J, 3)`` float32 local positions, ``(B, 3)`` origin
        and ``(B, 3, 3)`` world-from-local rotation, so that ``world = local @ R.T + origin``.
    """
    if heading not in HEADINGS:
        raise ValueError(f"heading must be one of {HEADINGS} (got {heading!r})")
    history_world = np.asarray(history_world, dtype=np.float32)
    origin = np.asarray(waist_world, dtype=np.float32)
    if history_world.ndim != 4 or history_world.shape[-1] != 3:
        raise ValueError(f"history_world must be (B, T, J, 3) (got {history_world.shape})")
    if origin.shape != (history_world.shape[0], 3):
        raise ValueError(f"waist_world must be ({history_world.shape[0]}, 3) (got {origin.shape})")
    centred = history_world - origin[:, None, None, :]
    if heading == "none":
        rotation = np.broadcast_to(np.eye(3, dtype=np.float32), (origin.shape[0], 3, 3)).copy()
        return centred, origin, rotation
    last = history_world[:, -1]
    rotation = heading_rotation(last[:, SHOULDER_INDICES[0]], last[:, SHOULDER_INDICES[1]])
    local = np.einsum("btjk,bkl->btjl", centred, rotation)  # local = centred @ R (R orthonormal)
    return local.astype(np.float32), origin, rotation


def to_world(local: np.ndarray, origin: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_local`: ``(B, T, J, 3)`` local -> world positions in metres."""
    local = np.asarray(local, dtype=np.float32)
    world = np.einsum("btjk,blk->btjl", local, np.asarray(rotation, dtype=np.float32))
    return world + np.asarray(origin, dtype=np.float32)[:, None, None, :]


@dataclass
class WindowSet:
    """A batch of windows with everything needed to train, evaluate and map back to the world.

    Attributes:
        history: ``(N, T_hist, J, 3)`` float32 local positions in metres (observed part).
        future: ``(N, T_fut, J, 3)`` float32 local positions in metres (what is to be forecast).
        origin: ``(N, 3)`` float32 world position (metres) of the waist at the last observed frame.
        rotation: ``(N, 3, 3)`` float32 world-from-local rotation (identity unless ``heading="canonical"``).
        is_transition: ``(N,)`` bool, True inside annotated (or cost-defined) transition windows.
        time_s: ``(N,)`` float64 episode time in seconds of the last observed frame.
        episode: ``(N,)`` int index into ``episode_names``.
        person: ``(N,)`` str name of the person the window belongs to.
        task: ``(N,)`` str task of the episode (``""`` when unknown).
        episode_names: names of the episodes the windows come from.
        dropped_missing: windows dropped because a joint was missing in one of their frames.
        config: the :class:`WindowConfig` that made them.
        waist: ``(N, T_hist, 3)`` float32 positions in metres of the waist reference
            (``config.waist``) over the observed frames, in the same local frame as ``history`` (so
            its last frame is the origin, ``0``); ``None`` for sets built without it. Forecasters
            whose config asks for the waist's own history (``MLPConfig.waist_input``) read it.
    """

    history: np.ndarray
    future: np.ndarray
    origin: np.ndarray
    rotation: np.ndarray
    is_transition: np.ndarray
    time_s: np.ndarray
    episode: np.ndarray
    person: np.ndarray
    task: np.ndarray
    episode_names: list[str] = field(default_factory=list)
    dropped_missing: int = 0
    config: WindowConfig = field(default_factory=WindowConfig)
    waist: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.waist is not None:
            expected = (self.history.shape[0], self.history.shape[1], 3)
            if self.waist.shape != expected:
                raise ValueError(f"WindowSet.waist must be {expected} metres (got shape {self.waist.shape})")

    def __len__(self) -> int:
        return int(self.history.shape[0])

    @property
    def num_transition(self) -> int:
        """Number of transition windows."""
        return int(self.is_transition.sum())

    def subset(self, index: np.ndarray | Sequence[int]) -> WindowSet:
        """Windows selected by an integer index array or a boolean mask (same episode table)."""
        idx = np.asarray(index)
        return WindowSet(
            history=self.history[idx],
            future=self.future[idx],
            origin=self.origin[idx],
            rotation=self.rotation[idx],
            is_transition=self.is_transition[idx],
            time_s=self.time_s[idx],
            episode=self.episode[idx],
            person=self.person[idx],
            task=self.task[idx],
            episode_names=list(self.episode_names),
            dropped_missing=self.dropped_missing,
            config=self.config,
            waist=None if self.waist is None else self.waist[idx],
        )

    def waist_world(self) -> np.ndarray:
        """World positions ``(N, T_hist, 3)`` of the waist over the observed part.

        Raises:
            ValueError: when the set was built without the waist (``waist`` is ``None``).
        """
        if self.waist is None:
            raise ValueError("WindowSet.waist_world: this set has no waist history (waist is None)")
        return to_world(self.waist[:, :, None, :], self.origin, self.rotation)[:, :, 0]

    def future_world(self, local_future: np.ndarray | None = None) -> np.ndarray:
        """World positions ``(N, T, J, 3)`` of ``local_future`` (default: the recorded future)."""
        return to_world(self.future if local_future is None else local_future, self.origin, self.rotation)

    def history_world(self) -> np.ndarray:
        """World positions ``(N, T_hist, J, 3)`` of the observed part."""
        return to_world(self.history, self.origin, self.rotation)

    @staticmethod
    def concat(parts: Sequence[WindowSet]) -> WindowSet:
        """Concatenate window sets made with the same config; episode tables are merged."""
        if not parts:
            raise ValueError("WindowSet.concat needs at least one WindowSet")
        config = parts[0].config
        if any(p.config != config for p in parts):
            raise ValueError("WindowSet.concat: all parts must share one WindowConfig")
        names: list[str] = []
        episodes = []
        waists = [p.waist for p in parts]
        for p in parts:
            episodes.append(p.episode + len(names))
            names.extend(p.episode_names)
        return WindowSet(
            history=np.concatenate([p.history for p in parts]),
            future=np.concatenate([p.future for p in parts]),
            origin=np.concatenate([p.origin for p in parts]),
            rotation=np.concatenate([p.rotation for p in parts]),
            is_transition=np.concatenate([p.is_transition for p in parts]),
            time_s=np.concatenate([p.time_s for p in parts]),
            episode=np.concatenate(episodes).astype(np.int64),
            person=np.concatenate([p.person for p in parts]),
            task=np.concatenate([p.task for p in parts]),
            episode_names=names,
            dropped_missing=sum(p.dropped_missing for p in parts),
            config=config,
            # The waist only when every part has it: a set is one type or the other.
            waist=None if any(w is None for w in waists) else np.concatenate(waists),  # type: ignore[arg-type]
        )

    @staticmethod
    def empty(config: WindowConfig | None = None) -> WindowSet:
        """A set with no windows (keeps shapes, so concatenation works)."""
        config = config or WindowConfig()
        j = len(config.joints)
        return WindowSet(
            history=np.zeros((0, config.history, j, 3), np.float32),
            future=np.zeros((0, config.horizon, j, 3), np.float32),
            origin=np.zeros((0, 3), np.float32),
            rotation=np.zeros((0, 3, 3), np.float32),
            is_transition=np.zeros(0, bool),
            time_s=np.zeros(0, np.float64),
            episode=np.zeros(0, np.int64),
            person=np.zeros(0, dtype="<U1"),
            task=np.zeros(0, dtype="<U1"),
            config=config,
            waist=np.zeros((0, config.history, 3), np.float32),
        )


def _transition_starts(episode: Episode, starts: np.ndarray, config: WindowConfig) -> np.ndarray:
    """Which window starts (model frame indices) lie inside an annotated transition window."""
    mask = np.zeros(starts.shape, dtype=bool)
    last = starts + config.length - 1
    for w in episode.transitions:
        start_f = int(round(w.start_s * config.model_rate_hz))
        end_f = int(round(w.end_s * config.model_rate_hz))
        mask |= (starts >= start_f - config.lead) & (last <= end_f)
    return mask


def make_windows(
    episode: Episode,
    config: WindowConfig | None = None,
    persons: Sequence[str] | None = None,
) -> WindowSet:
    """Cut one episode into windows (every person, or the named ones).

    Args:
        episode: the recording; it must contain ``config.joints`` and ``config.waist``.
        config: windowing protocol (default: the paper's).
        persons: persons to cut (default: all).

    Returns:
        A :class:`WindowSet`; windows touching a missing joint are dropped and counted.

    Raises:
        DataError: if a person or joint is not in the episode.
    """
    config = config or WindowConfig()
    names = list(episode.persons) if persons is None else list(persons)
    parts = []
    wanted = (*config.joints, config.waist)
    for person in names:
        positions, missing = episode.joints(person, wanted)
        if config.resample == "linear":
            pos, miss_joint, frame_times = resample_linear(
                positions, missing, episode.rate_hz, config.model_rate_hz
            )
        else:
            idx = resample_indices(episode.num_frames, episode.rate_hz, config.model_rate_hz)
            pos, miss_joint = positions[idx], missing[idx]  # (F25, J+1, 3), (F25, J+1)
            frame_times = idx.astype(np.float64) / episode.rate_hz
        if pos.shape[0] < config.length:
            parts.append(WindowSet.empty(config))
            continue
        miss = miss_joint.any(axis=1)  # (F25,)
        if not np.isfinite(pos[~miss]).all():
            raise DataError(episode.source, f"persons[{person!r}]", "non-finite position", "nan/inf")
        starts = np.arange(0, pos.shape[0] - config.length + 1, config.stride, dtype=np.int64)
        # A window is valid when none of its frames has a missing joint: sliding sum of the mask.
        csum = np.concatenate([[0], np.cumsum(miss.astype(np.int64))])
        bad = (csum[starts + config.length] - csum[starts]) > 0
        dropped = int(bad.sum())
        starts = starts[~bad]
        frames = starts[:, None] + np.arange(config.length)[None, :]
        seq = pos[frames]  # (N, L, J+1, 3)
        last = config.history - 1
        history_world = seq[:, : config.history, :-1]
        waist = seq[:, last, -1]
        history, origin, rotation = to_local(history_world, waist, config.heading)
        future = seq[:, config.history :, :-1] - origin[:, None, None, :]
        waist_hist = seq[:, : config.history, -1] - origin[:, None, :]  # (N, T_hist, 3)
        if config.heading != "none":
            future = np.einsum("btjk,bkl->btjl", future, rotation)
            waist_hist = np.einsum("btk,bkl->btl", waist_hist, rotation)
        n = starts.size
        parts.append(
            WindowSet(
                history=history.astype(np.float32),
                future=future.astype(np.float32),
                origin=origin,
                rotation=rotation,
                is_transition=_transition_starts(episode, starts, config),
                time_s=frame_times[starts + last],
                episode=np.zeros(n, np.int64),
                person=np.full(n, person),
                task=np.full(n, episode.task or ""),
                episode_names=[episode.name],
                dropped_missing=dropped,
                config=config,
                waist=waist_hist.astype(np.float32),
            )
        )
    if not parts:
        out = WindowSet.empty(config)
        out.episode_names = [episode.name]
        return out
    out = WindowSet.concat(parts)
    out.episode = np.zeros(len(out), np.int64)  # every part came from this one episode
    out.episode_names = [episode.name]
    return out


def make_window_set(
    episodes: Iterable[Episode],
    config: WindowConfig | None = None,
    persons: Sequence[str] | None = None,
) -> WindowSet:
    """Windows of many episodes; ``WindowSet.episode`` indexes ``WindowSet.episode_names``."""
    config = config or WindowConfig()
    parts = [make_windows(ep, config, persons) for ep in episodes]
    if not parts:
        return WindowSet.empty(config)
    out = WindowSet.concat(parts)
    if out.dropped_missing:
        logger.info("dropped %d windows touching a missing marker", out.dropped_missing)
    return out


def reaching_person_mask(
    windows: WindowSet, episodes: Sequence[Episode], tasks: Sequence[str] = ("reactive_stirring",)
) -> np.ndarray:
    """``(N,)`` bool: windows whose person may be in a transition.

    In reactive stirring only the partner who reaches into the pot makes the annotated transitions
    (the other person stirs on); the released loader meant to keep only that person's windows
    (its test for it never matches the file names, so it kept both). Training and evaluation both
    apply this rule, so the ``T-`` metrics and ``P_T`` describe the same windows. Episodes of other
    tasks, or without an annotated ``reaching_person``, keep every person.
    """
    ok = np.ones(len(windows), dtype=bool)
    by_name = {ep.name: ep for ep in episodes}
    for e, name in enumerate(windows.episode_names):
        ep = by_name.get(name)
        if ep is None or ep.task not in tasks or ep.reaching_person is None:
            continue
        ok[(windows.episode == e) & (windows.person != ep.reaching_person)] = False
    return ok


def cost_transition_mask(
    windows: WindowSet,
    cmax: Callable[[WindowSet], np.ndarray],
    delta_percent: float = 10.0,
) -> np.ndarray:
    """Transition windows defined by a cost instead of annotations (paper, Sec. 4.1).

    ``P_T(phi) ∝ P(phi) 1[C_max(phi) >= threshold]``. We read the paper's "percentile threshold delta"
    as keeping the ``delta_percent`` % of contexts with the highest ``C_max`` (the threshold is the
    ``100 - delta`` percentile of ``C_max`` over the given windows), since the point of ``P_T`` is to
    up-sample rare high-cost contexts; ties at the threshold are included.

    Args:
        windows: the contexts.
        cmax: function returning ``(N,)`` the maximum cost each context can induce.
        delta_percent: percentage of contexts to keep, in ``(0, 100]``.

    Returns:
        ``(N,)`` bool mask.
    """
    if not 0 < delta_percent <= 100:
        raise ValueError(f"delta_percent must be in (0, 100] (got {delta_percent!r})")
    values = np.asarray(cmax(windows), dtype=np.float64)
    if values.shape != (len(windows),):
        raise ValueError(f"cmax must return shape ({len(windows)},) (got {values.shape})")
    if not np.isfinite(values).all():
        raise ValueError("cmax returned a non-finite cost")
    if values.size == 0:
        return np.zeros(0, dtype=bool)
    threshold = np.percentile(values, 100.0 - delta_percent)
    return values >= threshold


def _checked_sampler_args(
    is_transition: np.ndarray, batch_size: int, rank: int, world_size: int
) -> np.ndarray:
    """The ``(N,)`` bool transition mask of a sampler, after checking what every sampler needs.

    Raises:
        ValueError: an empty or non-1-D mask, a batch size < 1, or a rank outside ``[0, world_size)``.
    """
    mask = np.asarray(is_transition, dtype=bool)
    if mask.ndim != 1 or mask.size == 0:
        raise ValueError(f"is_transition must be a non-empty (N,) mask (got shape {mask.shape})")
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1 (got {batch_size})")
    if not 0 <= rank < world_size:
        raise ValueError(f"need 0 <= rank < world_size (got rank={rank}, world_size={world_size})")
    return mask


class TransitionMixtureSampler:
    """Batches of window indices from ``Q = (1 - f) P + f P_T`` (ManiCast: ``f = 1/2``).

    Each batch takes ``round(f * batch_size)`` indices from the transition windows and the rest from all
    windows. Both streams walk through shuffled permutations (without replacement within a pass), so
    every window is seen once per pass. ``f = 0`` is plain shuffled MLE training, ``f = 1`` is
    ManiCast-T (transition windows only).

    Under data-parallel training each rank gets its own slice of every global batch (``rank``,
    ``world_size``), so the ranks together see exactly the single-process batches.

    Args:
        is_transition: ``(N,)`` bool mask of transition windows.
        batch_size: global batch size.
        transition_fraction: ``f`` in ``[0, 1]``.
        num_batches: batches per epoch; default ``ceil(N / batch_size)`` (or over the transition
            windows when ``f = 1``).
        seed: seed of the shuffles; call :meth:`set_epoch` to vary them per epoch.
        rank: this process's rank.
        world_size: number of processes.
    """

    def __init__(
        self,
        is_transition: np.ndarray,
        batch_size: int,
        transition_fraction: float = 0.5,
        num_batches: int | None = None,
        seed: int = 0,
        rank: int = 0,
        world_size: int = 1,
    ) -> None:
        if not 0.0 <= transition_fraction <= 1.0:
            raise ValueError(f"transition_fraction must be in [0, 1] (got {transition_fraction})")
        mask = _checked_sampler_args(is_transition, batch_size, rank, world_size)
        self.all_index = np.arange(mask.size)
        self.transition_index = np.flatnonzero(mask)
        self.batch_size = batch_size
        self.n_transition = int(round(transition_fraction * batch_size))
        if self.n_transition and self.transition_index.size == 0:
            raise ValueError("transition_fraction > 0 but there are no transition windows")
        self.n_all = batch_size - self.n_transition
        if num_batches is None:
            pool = self.all_index.size if self.n_all else self.transition_index.size
            num_batches = max(1, math.ceil(pool / batch_size))
        self.num_batches = num_batches
        self.seed = seed
        self.epoch = 0
        self.rank = rank
        self.world_size = world_size

    def set_epoch(self, epoch: int) -> None:
        """Vary the shuffles per epoch (deterministically)."""
        self.epoch = epoch

    def __len__(self) -> int:
        return self.num_batches

    @staticmethod
    def _stream(pool: np.ndarray, rng: np.random.Generator) -> Iterator[int]:
        while True:
            yield from rng.permutation(pool)

    def __iter__(self) -> Iterator[np.ndarray]:
        rng = np.random.default_rng([self.seed, self.epoch])
        all_stream = self._stream(self.all_index, rng)
        tr_stream = self._stream(self.transition_index, rng) if self.n_transition else iter(())
        for _ in range(self.num_batches):
            batch = np.fromiter(
                [
                    *(next(all_stream) for _ in range(self.n_all)),
                    *(next(tr_stream) for _ in range(self.n_transition)),
                ],
                dtype=np.int64,
                count=self.batch_size,
            )
            rng.shuffle(batch)
            yield batch[self.rank :: self.world_size]


class AlternatingTransitionSampler:
    """The release's ManiCast schedule: per iteration, one batch from ``P`` then one from ``P_T``.

    The authors' ``finetune.py`` zips a shuffled loader over all training windows (batch ``B``) with a
    shuffled loader over the transition windows (batch ``len(P_T) // len(P loader)``) and takes one
    optimizer step on each batch of a pair, so an epoch is ``ceil(N / B)`` iterations and
    ``2 ceil(N / B)`` optimizer steps, and passes once over ``P`` and about once over ``P_T``. This
    sampler yields the index batches of those steps in order: even steps from all windows, odd steps
    from the transition windows (:meth:`source` names them). Both streams walk through shuffled
    permutations (without replacement within a pass), as the loaders do.

    Under data-parallel training each rank gets its own slice of every global batch.

    Args:
        is_transition: ``(N,)`` bool mask of transition windows (at least one).
        batch_size: global batch size ``B`` of the ``P`` steps.
        transition_batch_size: global batch size of the ``P_T`` steps; default the release's
            ``max(1, N_T // ceil(N / B))`` (one pass over ``P_T`` per pass over ``P``).
        num_iterations: iterations (step pairs) per epoch; default ``ceil(N / B)``.
        seed: seed of the shuffles; call :meth:`set_epoch` to vary them per epoch.
        rank: this process's rank.
        world_size: number of processes.
    """

    SOURCES = ("all", "transition")

    def __init__(
        self,
        is_transition: np.ndarray,
        batch_size: int,
        transition_batch_size: int | None = None,
        num_iterations: int | None = None,
        seed: int = 0,
        rank: int = 0,
        world_size: int = 1,
    ) -> None:
        mask = _checked_sampler_args(is_transition, batch_size, rank, world_size)
        self.all_index = np.arange(mask.size)
        self.transition_index = np.flatnonzero(mask)
        if self.transition_index.size == 0:
            raise ValueError("the alternating schedule needs transition windows, found none")
        per_pass = max(1, math.ceil(mask.size / batch_size))
        if transition_batch_size is None:
            transition_batch_size = max(1, self.transition_index.size // per_pass)
        if transition_batch_size < 1:
            raise ValueError(f"transition_batch_size must be >= 1 (got {transition_batch_size})")
        if min(batch_size, transition_batch_size) < world_size:
            raise ValueError(
                f"batch sizes ({batch_size}, transition {transition_batch_size}) must be >= "
                f"world size {world_size}"
            )
        self.batch_size = batch_size
        self.transition_batch_size = int(transition_batch_size)
        self.num_iterations = per_pass if num_iterations is None else int(num_iterations)
        if self.num_iterations < 1:
            raise ValueError(f"num_iterations must be >= 1 (got {num_iterations})")
        self.seed = seed
        self.epoch = 0
        self.rank = rank
        self.world_size = world_size

    def set_epoch(self, epoch: int) -> None:
        """Vary the shuffles per epoch (deterministically)."""
        self.epoch = epoch

    def __len__(self) -> int:
        """Optimizer steps per epoch (two per iteration)."""
        return 2 * self.num_iterations

    @staticmethod
    def source(step: int) -> str:
        """Which stream step ``step`` of an epoch draws from: ``"all"`` (``P``) or ``"transition"``."""
        return AlternatingTransitionSampler.SOURCES[step % 2]

    def __iter__(self) -> Iterator[np.ndarray]:
        rng = np.random.default_rng([self.seed, self.epoch])
        streams = (
            _batched_permutations(self.all_index, self.batch_size, rng),
            _batched_permutations(self.transition_index, self.transition_batch_size, rng),
        )
        for _ in range(self.num_iterations):
            for stream in streams:
                yield next(stream)[self.rank :: self.world_size]


def _batched_permutations(pool: np.ndarray, size: int, rng: np.random.Generator) -> Iterator[np.ndarray]:
    """Endless batches of ``size`` indices walking through shuffled permutations of ``pool``.

    A batch that straddles the end of a permutation is completed from the next one (like a loader that
    never drops a last partial batch, but keeping every batch full).
    """
    buffer = np.zeros(0, dtype=np.int64)
    while True:
        while buffer.size < size:
            buffer = np.concatenate([buffer, rng.permutation(pool).astype(np.int64)])
        yield buffer[:size]
        buffer = buffer[size:]


def _groups(windows: WindowSet, eligible: np.ndarray) -> Iterator[np.ndarray]:
    """Index arrays of the eligible windows of each (episode, person), in time order."""
    idx = np.flatnonzero(eligible)
    if idx.size == 0:
        return
    order = np.lexsort((windows.time_s[idx], windows.person[idx], windows.episode[idx]))
    idx = idx[order]
    keys = np.stack([windows.episode[idx].astype(str), windows.person[idx].astype(str)], axis=1)
    change = np.flatnonzero((keys[1:] != keys[:-1]).any(axis=1)) + 1
    yield from np.split(idx, change)


def random_transition_mask(
    windows: WindowSet, transition: np.ndarray, eligible: np.ndarray, seed: int = 0
) -> np.ndarray:
    """The "random" control of ``P_T``: as many windows as ``transition`` holds, drawn at random.

    Per task, ``transition[task].sum()`` windows are drawn uniformly without replacement from that
    task's ``eligible`` windows (real transitions included), so the control has the size and task mix
    of the real ``P_T`` and no information about where transitions are. A task whose every eligible
    window is a transition (table setting in the release's reading) keeps them all.

    Args:
        windows: the windows.
        transition: ``(N,)`` bool, the real transition mask (a subset of ``eligible``).
        eligible: ``(N,)`` bool, windows that may be transitions (stirring: the reaching person's).
        seed: seed of the draw (the training seed: each seed draws its own subset).

    Returns:
        ``(N,)`` bool mask with ``out.sum() == transition.sum()`` per task.
    """
    transition, eligible = _check_masks(windows, transition, eligible)
    out = np.zeros(len(windows), dtype=bool)
    for k, task in enumerate(sorted({str(t) for t in windows.task})):
        in_task = windows.task == task
        pool = np.flatnonzero(in_task & eligible)
        count = int((transition & in_task).sum())
        rng = np.random.default_rng([seed, 1, k])
        out[rng.choice(pool, size=count, replace=False)] = True
    return out


def shuffled_transition_mask(
    windows: WindowSet, transition: np.ndarray, eligible: np.ndarray, seed: int = 0
) -> np.ndarray:
    """The "shuffled annotations" control of ``P_T``: each episode's transition runs moved at random.

    Within each (episode, person), the eligible windows in time order form a sequence in which the
    transition windows make runs (one per annotated window, with its lead). The runs keep their
    lengths and are put back, in random order, at uniformly random non-overlapping positions of the same
    sequence (every arrangement of the runs among the non-transition windows is equally likely). The
    count per episode and person, hence per task, is unchanged; only where the annotations are is lost.

    Args:
        windows: the windows.
        transition: ``(N,)`` bool, the real transition mask (a subset of ``eligible``).
        eligible: ``(N,)`` bool, windows that may be transitions (stirring: the reaching person's).
        seed: seed of the placement.

    Returns:
        ``(N,)`` bool mask with the same number of transition windows per episode and person.
    """
    transition, eligible = _check_masks(windows, transition, eligible)
    out = np.zeros(len(windows), dtype=bool)
    rng = np.random.default_rng([seed, 2])
    for group in _groups(windows, eligible):
        flags = transition[group]
        if not flags.any() or flags.all():
            out[group] = flags
            continue
        edges = np.diff(np.concatenate([[0], flags.astype(np.int8), [0]]))
        runs = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)  # lengths of the True runs
        runs = rng.permutation(runs)
        free = int(flags.size - runs.sum())
        tokens = free + runs.size  # each run is one token among the non-transition windows
        is_run = np.zeros(tokens, dtype=bool)
        is_run[rng.choice(tokens, size=runs.size, replace=False)] = True
        lengths = np.ones(tokens, dtype=np.int64)
        lengths[is_run] = runs
        placed = np.repeat(is_run, lengths)
        out[group] = placed
    return out


def _check_masks(windows: WindowSet, transition: np.ndarray, eligible: np.ndarray) -> tuple[np.ndarray, ...]:
    n = len(windows)
    masks = tuple(np.asarray(m, dtype=bool) for m in (transition, eligible))
    for name, m in zip(("transition", "eligible"), masks, strict=True):
        if m.shape != (n,):
            raise ValueError(f"{name} must be a ({n},) mask (got shape {m.shape})")
    if (masks[0] & ~masks[1]).any():
        raise ValueError("transition windows must be eligible (transition & ~eligible is not empty)")
    return masks


def split_episodes(
    episodes: Sequence[Episode], fractions: tuple[float, float, float] = (0.8, 0.1, 0.1), seed: int = 0
) -> dict[str, list[Episode]]:
    """Split episodes (not windows) into train/val/test, deterministically for a seed.

    Episodes whose ``metadata["split"]`` is set (e.g. read from a CoMaD directory) keep it; the others
    are shuffled with ``seed`` and cut by ``fractions`` (the paper's 8:1:1).
    """
    if len(fractions) != 3 or any(f < 0 for f in fractions) or not math.isclose(sum(fractions), 1.0):
        raise ValueError(f"fractions must be 3 non-negative numbers summing to 1 (got {fractions})")
    out: dict[str, list[Episode]] = {"train": [], "val": [], "test": []}
    free = []
    for ep in episodes:
        split = ep.metadata.get("split")
        if split is None:
            free.append(ep)
        elif split in out:
            out[split].append(ep)
        else:
            raise DataError(ep.source, "metadata.split", "must be train, val or test", split)
    order = np.random.default_rng(seed).permutation(len(free))
    n_train = int(round(fractions[0] * len(free)))
    n_val = int(round(fractions[1] * len(free)))
    for rank, i in enumerate(order):
        key = "train" if rank < n_train else "val" if rank < n_train + n_val else "test"
        out[key].append(free[i])
    return out
