"""Everything a closed-loop run records, and its file format (one ``.npz`` per run).

Per MPC step (``N`` steps at 50 Hz) a :class:`Recording` keeps the robot state and end effector,
the task's mode and target, the forecast it planned with (final pose and the wrists' whole
horizon), the partner's actual pose and the actual human-robot distance. Per human frame (``F``
frames at 120 Hz) it keeps what the released offline evaluation reads: the forecast final wrists
and the largest x over the partner's 7 joints and back-waist markers. Metadata (task, forecaster,
episode, seed, configs) is a JSON-ready dict stored beside the arrays.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from manicast.skeleton import WRIST_INDICES

if TYPE_CHECKING:
    from manicast.sim.loop import LoopStep

#: Arrays of a recording and their per-sample shapes (first axis: N MPC steps or F frames).
STEP_ARRAYS: dict[str, tuple[int, ...]] = {
    "times": (),
    "frame": (),
    "q": (7,),
    "qd": (7,),
    "ee": (3,),
    "mode": (),
    "progress": (),
    "target": (3,),
    "cost": (),
    "stopped": (),
    "distance": (),
    "human": (7, 3),
    "waist": (3,),
    "forecast_final": (7, 3),
    "forecast_wrists": (25, 2, 3),
    "compute_ms": (),
}
FRAME_ARRAYS: dict[str, tuple[int, ...]] = {
    "frame_times": (),
    "frame_forecast_wrists": (2, 3),
    "frame_current_x_max": (),
    "frame_wrists": (2, 3),
}


@dataclass
class Recording:
    """One closed-loop run (see the module docstring). Arrays are float64/int64 NumPy.

    Attributes:
        times: ``(N,)`` MPC step times, seconds from the start of the episode.
        frame: ``(N,)`` the human frame whose forecast the step used.
        q: ``(N, 7)`` joint positions at the step (before its command), radians.
        qd: ``(N, 7)`` joint velocities, rad/s.
        ee: ``(N, 3)`` end-effector position, world metres.
        mode: ``(N,)`` index of the task mode into ``meta["modes"]``.
        progress: ``(N,)`` the task's progress counter (table setting: goals reached so far).
        target: ``(N, 3)`` the task's end-effector target, world metres (NaN where none).
        cost: ``(N,)`` best sampled plan cost (NaN for a hold-and-stop command).
        stopped: ``(N,)`` 1 where the planner held and stopped.
        distance: ``(N,)`` actual human-robot distance (robot spheres to the partner's capsules at
            that time), metres.
        human: ``(N, 7, 3)`` the partner's actual joints at the step, metres.
        waist: ``(N, 3)`` the partner's waist reference, metres.
        forecast_final: ``(N, 7, 3)`` the last forecast step of the forecast used, metres.
        forecast_wrists: ``(N, 25, 2, 3)`` the forecast wrists over the horizon, metres.
        compute_ms: ``(N,)`` wall time of the MPC command, milliseconds.
        frame_times: ``(F,)`` seconds of every human frame.
        frame_forecast_wrists: ``(F, 2, 3)`` final-step forecast wrists at every frame, metres.
        frame_current_x_max: ``(F,)`` the release's current stirring signal, metres.
        frame_wrists: ``(F, 2, 3)`` the partner's actual wrists at every frame, metres.
        meta: task, forecaster, episode, partner, seed, modes, configs, timings.
    """

    times: np.ndarray
    frame: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    ee: np.ndarray
    mode: np.ndarray
    progress: np.ndarray
    target: np.ndarray
    cost: np.ndarray
    stopped: np.ndarray
    distance: np.ndarray
    human: np.ndarray
    waist: np.ndarray
    forecast_final: np.ndarray
    forecast_wrists: np.ndarray
    compute_ms: np.ndarray
    frame_times: np.ndarray
    frame_forecast_wrists: np.ndarray
    frame_current_x_max: np.ndarray
    frame_wrists: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.times)
        f = len(self.frame_times)
        for name, shape in STEP_ARRAYS.items():
            arr = np.asarray(getattr(self, name))
            if arr.shape[1:] != shape or arr.shape[0] != n:
                raise ValueError(f"Recording.{name}: expected shape {(n, *shape)} (got {arr.shape})")
            setattr(self, name, arr)
        for name, shape in FRAME_ARRAYS.items():
            arr = np.asarray(getattr(self, name))
            if arr.shape[1:] != shape or arr.shape[0] != f:
                raise ValueError(f"Recording.{name}: expected shape {(f, *shape)} (got {arr.shape})")
            setattr(self, name, arr)

    @property
    def modes(self) -> tuple[str, ...]:
        """Names of the task modes, indexed by :attr:`mode`."""
        return tuple(self.meta.get("modes", ()))

    def mode_mask(self, name: str) -> np.ndarray:
        """``(N,)`` bool, True where the task was in mode ``name``."""
        if name not in self.modes:
            raise ValueError(f"Recording: unknown mode {name!r} (modes: {self.modes})")
        return self.mode == self.modes.index(name)

    @property
    def num_steps(self) -> int:
        """``N``."""
        return int(len(self.times))

    def save(self, path: str | Path) -> Path:
        """Write the run to ``path`` (``.npz``, compressed; metadata as JSON inside)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "meta"}
        np.savez_compressed(path, meta=np.asarray(json.dumps(self.meta, default=_json_default)), **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> Recording:
        """Read a run written by :meth:`save`.

        Raises:
            FileNotFoundError: if the file does not exist; ValueError if it is not a recording.
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such recording")
        with np.load(path, allow_pickle=False) as data:
            missing = [n for n in (*STEP_ARRAYS, *FRAME_ARRAYS, "meta") if n not in data.files]
            if missing:
                raise ValueError(f"{path}: not a closed-loop recording (missing {missing})")
            kwargs = {n: data[n] for n in (*STEP_ARRAYS, *FRAME_ARRAYS)}
            meta = json.loads(str(data["meta"]))
        return cls(**kwargs, meta=meta)


class StepRecorder:
    """Collects the per-step arrays of a :class:`Recording`, offline and live (one row per MPC step)."""

    def __init__(self) -> None:
        self.rows: dict[str, list[Any]] = {k: [] for k in STEP_ARRAYS if k != "distance"}

    def __len__(self) -> int:
        return len(self.rows["times"])

    def add(
        self,
        step: LoopStep,
        mode: int,
        frame: int,
        human: np.ndarray,
        waist: np.ndarray,
        forecast: np.ndarray,
        measured: Any = None,
        measured_ee: np.ndarray | None = None,
    ) -> None:
        """Record one step.

        Args:
            step: what the control loop saw and decided.
            mode: index of the task's mode into its ``modes``.
            frame: the human frame whose forecast the step used.
            human: ``(J, 3)`` the partner's actual joints at the step, metres.
            waist: ``(3,)`` the partner's waist reference, metres.
            forecast: ``(T_fut, J, 3)`` the forecast the step planned with, metres.
            measured: the arm's measured :class:`~manicast.runtime.interfaces.ArmState` when the
                step planned from another state (a live arm); its ``q``/``qd`` are recorded.
            measured_ee: ``(3,)`` world metres, the end effector at ``measured.q`` (with ``measured``).
        """
        status, command = step.status, step.command
        forecast = np.asarray(forecast)
        row = self.rows
        row["times"].append(step.time_s)
        row["frame"].append(frame)
        q, qd = (step.state[0], step.state[1]) if measured is None else (measured.q, measured.qd)
        row["q"].append(np.array(q, dtype=np.float64))
        row["qd"].append(np.array(qd, dtype=np.float64))
        row["ee"].append(step.ee if measured_ee is None else np.asarray(measured_ee, dtype=np.float64))
        row["mode"].append(mode)
        row["progress"].append(float(status.info.get("progress", 0.0)))
        row["target"].append(np.full(3, np.nan) if status.target is None else np.asarray(status.target))
        row["cost"].append(command.cost)
        row["stopped"].append(int(command.stopped))
        row["human"].append(np.asarray(human, dtype=np.float64))
        row["waist"].append(np.asarray(waist, dtype=np.float64))
        row["forecast_final"].append(forecast[-1].astype(np.float64))
        row["forecast_wrists"].append(forecast[:, list(WRIST_INDICES)].astype(np.float64))
        row["compute_ms"].append(step.compute_ms)

    def arrays(self, distance: np.ndarray) -> dict[str, np.ndarray]:
        """The step arrays with the ``(N,)`` human-robot ``distance`` (metres) added."""
        # Shaped by STEP_ARRAYS even with no row (a live run that ended before its first step).
        out = {k: np.asarray(v).reshape(len(v), *STEP_ARRAYS[k]) for k, v in self.rows.items()}
        out["distance"] = np.asarray(distance).reshape(-1)
        return {k: out[k] for k in STEP_ARRAYS}


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, tuple):
        return list(value)
    return str(value)
