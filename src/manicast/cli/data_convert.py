"""``manicast data convert INPUT OUTPUT.c3d``: write motion, or a recorded run, as C3D.

INPUT is any motion file or directory ``manicast data info`` reads (``--format``, ``--up-axis``,
``--joint-map`` as there), or a run recording (``run.npz`` of ``manicast run --record DIR`` or of
the closed-loop evaluation), so a live run opens in Mokka, Nexus or any C3D tool:

* a motion source with one episode goes to OUTPUT (a ``.c3d`` file); several go to OUTPUT as a
  directory, one ``<episode>.c3d`` each;
* a recording becomes the partner's 7 joints and waist (``partner:<joint>``), the final pose of the
  forecast the planner used (``forecast:<joint>``) and the robot's end effector (``robot_ee``), at
  the MPC steps, resampled linearly onto a uniform grid at the steps' median rate (a live run's
  steps are not evenly spaced).

An existing output file is refused unless ``--force``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from manicast.data.episode import Episode, PersonTrack
from manicast.data.io import FORMATS, read_episodes
from manicast.data.joint_maps import JOINT_MAP_PRESETS
from manicast.data.rotations import UP_AXES
from manicast.errors import DataError
from manicast.skeleton import FORECAST_JOINTS, WAIST_JOINT

#: Arrays that tell a run recording's ``.npz`` from an AMASS one.
_RECORDING_KEYS = ("frame_times", "forecast_final", "q", "meta")


def register(groups: dict[str, argparse._SubParsersAction]) -> None:
    """Add ``data convert`` to the ``data`` group."""
    parser = groups["data"].add_parser(
        "convert",
        help="write motion or a recorded run as C3D (Mokka, Nexus, ...)",
        description=__doc__.splitlines()[0],
    )
    parser.add_argument("input", type=Path, help="a motion file or directory, or a run recording .npz")
    parser.add_argument("output", type=Path, help="the .c3d file (a directory for several episodes)")
    parser.add_argument("--format", choices=sorted(FORMATS), help="force the input format (default: detect)")
    parser.add_argument("--up-axis", choices=UP_AXES, default=None, help="the input's up axis")
    parser.add_argument("--smpl-skeleton", type=Path, default=None, help="SMPL skeleton file for AMASS .npz")
    parser.add_argument(
        "--joint-map",
        default=None,
        metavar="FILE|PRESET",
        help=f"C3D / Motive CSV input: a JSON map or a preset ({', '.join(JOINT_MAP_PRESETS)})",
    )
    parser.add_argument("--units", choices=("mm", "cm", "m"), default="mm", help="length unit written")
    parser.add_argument("--force", action="store_true", help="overwrite existing output files")
    parser.set_defaults(handler=run_convert)


def is_recording(path: Path) -> bool:
    """Whether ``path`` is a run recording ``.npz`` (not an AMASS one)."""
    if path.suffix.lower() != ".npz" or not path.is_file():
        return False
    with np.load(path, allow_pickle=False) as data:
        return all(k in data.files for k in _RECORDING_KEYS)


def recording_episode(path: Path) -> Episode:
    """A run recording as an episode: partner, forecast final pose and end effector (see module doc).

    Raises:
        DataError: for a recording with fewer than two steps or step times that do not increase.
    """
    from manicast.sim.recording import Recording

    rec = Recording.load(path)
    times = np.asarray(rec.times, dtype=np.float64)
    if times.size < 2 or not np.all(np.diff(times) > 0):
        raise DataError(path, "times", "needs two or more increasing MPC step times", times[:5].tolist())
    rate = float(1.0 / np.median(np.diff(times)))
    grid = times[0] + np.arange(int(np.floor((times[-1] - times[0]) * rate + 1e-9)) + 1) / rate

    def resample(values: np.ndarray) -> np.ndarray:
        flat = np.asarray(values, dtype=np.float64).reshape(len(times), -1)
        out = np.stack([np.interp(grid, times, flat[:, k]) for k in range(flat.shape[1])], axis=1)
        return out.reshape(len(grid), *np.shape(values)[1:])

    partner = np.concatenate([resample(rec.human), resample(rec.waist)[:, None]], axis=1)
    forecast = resample(rec.forecast_final)
    objects = {"robot_ee": resample(rec.ee)}
    objects.update({f"forecast:{j}": forecast[:, k] for k, j in enumerate(FORECAST_JOINTS)})
    name = str(rec.meta.get("episode") or path.stem)
    return Episode(
        persons={"partner": PersonTrack.from_positions(partner)},
        joint_names=(*FORECAST_JOINTS, WAIST_JOINT),
        rate_hz=rate,
        name=name,
        source=str(path),
        objects=objects,
        metadata={"format": "recording", "start_s": float(times[0])},
    )


def run_convert(args: argparse.Namespace) -> int:
    """Handler of ``data convert``."""
    from manicast.data.c3d import write_c3d

    if is_recording(args.input):
        episodes = [recording_episode(args.input)]
    else:
        episodes = read_episodes(
            args.input,
            format=args.format,
            up_axis=args.up_axis,
            smpl_skeleton=args.smpl_skeleton,
            joint_map=args.joint_map,
        )
    if len(episodes) == 1 and args.output.suffix.lower() == ".c3d":
        targets = [args.output]
    else:
        if args.output.suffix.lower() == ".c3d":
            problem = "several episodes need an output directory"
            raise DataError(args.input, "episodes", problem, len(episodes))
        targets = [args.output / f"{e.name or f'episode_{i}'}.c3d" for i, e in enumerate(episodes)]
    existing = [t for t in targets if t.exists()]
    if existing and not args.force:
        raise DataError(existing[0], "output", "exists; pass --force to overwrite", str(existing[0]))
    for episode, target in zip(episodes, targets, strict=True):
        write_c3d(target, episode, units=args.units)
        print(f"wrote {target} ({episode.num_frames} frames at {episode.rate_hz:g} Hz)")
    return 0
