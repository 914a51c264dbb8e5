"""Reading options shared by every command that reads motion data (``--data`` sources).

``--joint-map FILE|PRESET`` (JSON: forecast joint -> file joint, marker or bone; presets for C3D and
Motive CSV marker names, :mod:`manicast.data.joint_maps`) is for BVH files whose naming convention
the reader cannot detect (:mod:`manicast.data.bvh_conventions`) and for C3D / Motive CSV labels no
preset fits; ``--length-unit`` (``cm``, ``m``, ``mm``, ``inch``, ``cmu`` or metres per unit) for a
BVH unit the arm's length cannot decide; ``--up-axis`` overrides the detected or the format's up
axis; ``--smpl-skeleton`` is what AMASS ``.npz`` needs.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from manicast.data.bvh_conventions import LENGTH_UNITS, parse_length_unit
from manicast.data.joint_maps import JOINT_MAP_PRESETS
from manicast.data.rotations import UP_AXES


def _unit(text: str) -> str:
    try:
        parse_length_unit(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return text


def add_read_options(parser: argparse.ArgumentParser, *, smpl_skeleton: bool = True) -> None:
    """Add ``--joint-map``, ``--length-unit``, ``--up-axis`` (and ``--smpl-skeleton``) to ``parser``."""
    parser.add_argument(
        "--joint-map",
        default=None,
        metavar="FILE|PRESET",
        help="JSON object forecast joint -> file joint (BVH), marker or bone (C3D, Motive CSV), or a "
        f"C3D/Motive preset ({', '.join(JOINT_MAP_PRESETS)}); default: BVH detected (CMU, Bandai "
        "Namco, LaFAN1, Mixamo, SMPL), C3D/Motive the first preset that fits",
    )
    parser.add_argument(
        "--length-unit",
        type=_unit,
        default=None,
        metavar="UNIT",
        help=f"BVH: the file's length unit, one of {'/'.join(LENGTH_UNITS)} or metres per unit "
        "(default: detected from the arm's length)",
    )
    parser.add_argument(
        "--up-axis",
        choices=UP_AXES,
        default=None,
        help="the source's up axis (default: BVH detected from the trunk, others the format's)",
    )
    if smpl_skeleton:
        parser.add_argument(
            "--smpl-skeleton", type=Path, default=None, help="SMPL skeleton file for AMASS .npz"
        )


def read_options(args: argparse.Namespace) -> dict[str, Any]:
    """Keyword options of :func:`manicast.data.io.read_episodes` from the parsed options (only those set)."""
    out: dict[str, Any] = {}
    if getattr(args, "joint_map", None) is not None:
        out["joint_map"] = args.joint_map
    if getattr(args, "length_unit", None) is not None:
        out["length_unit"] = args.length_unit
    if getattr(args, "up_axis", None) is not None:
        out["up_axis"] = args.up_axis
    if getattr(args, "smpl_skeleton", None) is not None:
        out["smpl_skeleton"] = args.smpl_skeleton
    return out
