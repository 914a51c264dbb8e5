"""An animation (GIF) of one closed-loop run: the partner's skeleton, its forecast, and the arm.

Two views side by side (top: x-y, side: x-z, world frame), drawn with matplotlib and written with
Pillow (:class:`matplotlib.animation.PillowWriter`): the partner's current skeleton (black), the
forecast final pose (the model's colour, dashed) and both forecast wrist paths over the horizon,
and the Franka's links from its recorded joints (blue), with the task's target.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from matplotlib.animation import FuncAnimation, PillowWriter  # noqa: E402

from manicast.report.figures import color  # noqa: E402
from manicast.robot.kinematics import FrankaKinematics  # noqa: E402
from manicast.sim.recording import Recording  # noqa: E402
from manicast.sim.rollout import robot_config  # noqa: E402
from manicast.skeleton import FORECAST_BONES  # noqa: E402

#: Frames of the arm drawn as a polyline: base, joints 1-7, flange, hand, tool centre point.
ARM_CHAIN: tuple[int, ...] = (0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10)


def arm_links(rec: Recording) -> np.ndarray:
    """``(N, L, 3)`` link origins of the recorded joints, world metres."""
    kin = FrankaKinematics(robot_config(tuple(rec.meta["robot_base"])), dtype=torch.float64)
    fk = kin.forward(torch.from_numpy(np.asarray(rec.q, dtype=np.float64)), with_links=True)
    assert fk.link_pos is not None
    return fk.link_pos.numpy()[:, list(ARM_CHAIN)]


def animate_run(
    rec: Recording, path: str | Path, fps: int = 10, max_seconds: float = 20.0, start_s: float | None = None
) -> Path:
    """Write a GIF of a run (see the module docstring).

    Args:
        rec: the recording.
        path: ``.gif`` file to write.
        fps: frames per second of the animation (the run is subsampled to it; real time).
        max_seconds: longest stretch animated, seconds of the run.
        start_s: where the animation starts (default: the run's start).

    Returns:
        The path written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mpc_hz = 1.0 / float(np.median(np.diff(rec.times))) if rec.num_steps > 1 else 50.0
    stride = max(1, int(round(mpc_hz / fps)))
    t0 = rec.times[0] if start_s is None else start_s
    idx = np.flatnonzero((rec.times >= t0) & (rec.times <= t0 + max_seconds))[::stride]
    if idx.size == 0:
        raise ValueError(f"animate_run: no recorded step after {t0} s")
    links = arm_links(rec)
    name = rec.meta.get("forecaster", "")
    c = color(name)
    pts = np.concatenate([rec.human[idx].reshape(-1, 3), links[idx].reshape(-1, 3)])
    lo, hi = pts.min(axis=0) - 0.1, pts.max(axis=0) + 0.1
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.6))
    views = ((0, 1, "y (m)", "top view"), (0, 2, "z (m)", "side view"))
    artists = []
    for ax, (i, j, lab, title) in zip(axes, views, strict=True):
        ax.set_xlim(lo[i], hi[i])
        ax.set_ylim(lo[j], hi[j])
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel(lab)
        ax.set_title(title)
        bones = [ax.plot([], [], color="black", lw=2)[0] for _ in FORECAST_BONES]
        fbones = [ax.plot([], [], color=c, lw=1, ls="--")[0] for _ in FORECAST_BONES]
        paths = [ax.plot([], [], color=c, lw=1, alpha=0.7)[0] for _ in range(2)]
        arm = ax.plot([], [], color="#1f3b99", lw=3, marker="o", ms=3)[0]
        target = ax.plot([], [], "k+", ms=10)[0]
        artists.append((i, j, bones, fbones, paths, arm, target))
    label = fig.suptitle("")

    def draw(k: int) -> list:
        step = idx[k]
        out = []
        for i, j, bones, fbones, paths, arm, target in artists:
            for line, (a, b) in zip(bones, FORECAST_BONES, strict=True):
                line.set_data(rec.human[step, [a, b], i], rec.human[step, [a, b], j])
            for line, (a, b) in zip(fbones, FORECAST_BONES, strict=True):
                line.set_data(rec.forecast_final[step, [a, b], i], rec.forecast_final[step, [a, b], j])
            for w, line in enumerate(paths):
                line.set_data(rec.forecast_wrists[step, :, w, i], rec.forecast_wrists[step, :, w, j])
            arm.set_data(links[step, :, i], links[step, :, j])
            tgt = rec.target[step]
            target.set_data(
                [tgt[i]] if np.isfinite(tgt).all() else [], [tgt[j]] if np.isfinite(tgt).all() else []
            )
            out += [*bones, *fbones, *paths, arm, target]
        mode = rec.modes[int(rec.mode[step])] if rec.modes else ""
        label.set_text(
            f"{rec.meta.get('task', '')} {rec.meta.get('episode', '')} with {name}: "
            f"t = {rec.times[step]:.2f} s, "
            f"mode {mode}, distance {rec.distance[step] * 100:.0f} cm"
        )
        return [*out, label]

    anim = FuncAnimation(fig, draw, frames=idx.size, blit=False)
    anim.save(path, writer=PillowWriter(fps=fps))
    plt.close(fig)
    return path
