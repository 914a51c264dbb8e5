"""The table of bad input files: each case writes one malformed input for one reader.

A case is ``(id, build)``: ``build(tmp)`` writes the input under ``tmp`` and returns
``(argv, names)``: the ``manicast`` arguments that read it and the strings the one-line error must
contain (the input's file name at least). Every base input is valid (a test checks that), so each
case differs from a readable file by exactly the defect its id names.
"""

from __future__ import annotations

import functools
import json
import os
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import test_data_bvh as _toy_bvh  # every test folder is on sys.path (tests/conftest.py)
import test_data_cmu as _toy_cmu

from manicast.data.amass import save_smpl_skeleton
from manicast.data.bvh import write_bvh
from manicast.data.comad import write_comad_episode
from manicast.data.episode import Episode, PersonTrack
from manicast.data.synth.generate import generate_episode, participants

Build = Callable[[Path], tuple[list[str], list[str]]]

# ----------------------------------------------------------------------------- valid bases


@functools.lru_cache(maxsize=1)
def comad_base_text() -> str:
    """A valid two-person CoMaD episode (2 s at 120 Hz, a generated body), as JSON text."""
    import tempfile

    ep = generate_episode("handover", 0, participants(0), 0, quick=True).episode
    persons = {
        name: PersonTrack(track.positions[:240].copy(), track.missing[:240].copy())
        for name, track in ep.persons.items()
    }
    small = Episode(
        persons=persons, joint_names=ep.joint_names, rate_hz=ep.rate_hz, task="handover", name="h"
    )
    with tempfile.TemporaryDirectory() as tmp:
        path = write_comad_episode(small, Path(tmp) / "handover_0.json", decimals=4)
        return path.read_text(encoding="utf-8")


def comad_base() -> dict:
    return json.loads(comad_base_text())


# The toy ASF/AMC of the CMU reader's tests (a valid trial: thorax, neck, arms; 0.45 m per unit).
TOY_ASF = _toy_cmu.TOY_ASF
TOY_AMC = _toy_cmu.TOY_AMC


def write_cmu(tmp: Path, asf: str = TOY_ASF, amc: str | bytes = TOY_AMC) -> Path:
    d = tmp / "cmu"
    d.mkdir(parents=True, exist_ok=True)
    (d / "toy.asf").write_text(asf, encoding="utf-8")
    path = d / "toy_01.amc"
    if isinstance(amc, bytes):
        path.write_bytes(amc)
    else:
        path.write_text(amc, encoding="utf-8")
    return path


@functools.lru_cache(maxsize=1)
def bvh_base_text() -> str:
    """A valid BVH: the BVH reader tests' CMU-named upper body in cm, 4 frames of slow motion.

    In cm (the toy's 0.1 m units times 10) the reader detects the unit from the arm's length (55 cm),
    as it does for a user's file given without ``--length-unit``.
    """
    import dataclasses
    import tempfile

    joints = [dataclasses.replace(j, offset=j.offset * 10.0) for j in _toy_bvh._toy_joints()]
    values = np.zeros((4, sum(len(j.channels) for j in joints)))
    values[:, 0] = np.arange(4) * 0.1  # the root drifts 1 mm per frame
    with tempfile.TemporaryDirectory() as tmp:
        return write_bvh(Path(tmp) / "toy.bvh", joints, values, 1 / 120).read_text()


def smpl_rest_joints() -> np.ndarray:
    """A plausible SMPL rest pose (24 joints, metres, z up): a standing adult's upper body."""
    j = np.zeros((24, 3))
    j[:, 2] = 1.0
    table = {
        0: (0, 0, 1.0),
        3: (0, 0, 1.1),
        6: (0, 0, 1.25),
        9: (0, 0, 1.35),
        12: (0, 0, 1.5),
        15: (0, 0, 1.6),
        13: (0.08, 0, 1.45),
        14: (-0.08, 0, 1.45),
        16: (0.18, 0, 1.42),
        17: (-0.18, 0, 1.42),
        18: (0.45, 0, 1.42),
        19: (-0.45, 0, 1.42),
        20: (0.7, 0, 1.42),
        21: (-0.7, 0, 1.42),
        22: (0.8, 0, 1.42),
        23: (-0.8, 0, 1.42),
        1: (0.1, 0, 0.95),
        2: (-0.1, 0, 0.95),
    }
    for i, p in table.items():
        j[i] = p
    return j


def write_amass(tmp: Path, **fields) -> tuple[Path, Path]:
    d = tmp / "amass"
    d.mkdir(parents=True, exist_ok=True)
    skel = save_smpl_skeleton(d / "skeleton.npz", smpl_rest_joints())
    base = {
        "poses": np.zeros((6, 156)),
        "trans": np.zeros((6, 3)),
        "mocap_framerate": np.array(60.0),
        "betas": np.zeros(16),
    }
    base.update(fields)
    base = {k: v for k, v in base.items() if v is not None}
    path = d / "motion.npz"
    with path.open("wb") as fh:
        np.savez(fh, **base)
    return path, skel


OPTI_SEGMENTS = {
    "hip": (0, 0, 1.0),
    "ab": (0, 0, 1.1),
    "chest": (0, 0, 1.25),
    "neck": (0, 0, 1.45),
    "head": (0, 0, 1.55),
    "LShoulder": (0.05, 0, 1.42),
    "RShoulder": (-0.05, 0, 1.42),
    "LUArm": (0.18, 0, 1.42),
    "RUArm": (-0.18, 0, 1.42),
    "LFArm": (0.45, 0, 1.42),
    "RFArm": (-0.45, 0, 1.42),
    "LHand": (0.7, 0, 1.42),
    "RHand": (-0.7, 0, 1.42),
}
OPTI_HEADER = "x,y,z,q0,q1,q2,q3"


def opti_rows(position, frames: int = 12) -> list[str]:
    x, y, z = position
    return [f"{x + 0.001 * f:.4f},{y:.4f},{z:.4f},0,0,0,1" for f in range(frames)]


def write_optitrack(tmp: Path, edit: Callable[[Path], None] | None = None) -> Path:
    d = tmp / "opti"
    d.mkdir(parents=True, exist_ok=True)
    for person, dx in (("giver", 0.0), ("taker", 1.5)):
        for seg, (x, y, z) in OPTI_SEGMENTS.items():
            rows = opti_rows((x + dx, y, z))
            (d / f"{person}_{seg}_pose_saved.csv").write_text("\n".join([OPTI_HEADER, *rows]) + "\n")
    (d / "Wrench_giver_saved.csv").write_text("Fx,Fy,Fz,Tx,Ty,Tz\n0,0,0,0,0,0\n")
    if edit is not None:
        edit(d)
    return d


# ----------------------------------------------------------------------------- CoMaD cases


def _comad_file(tmp: Path, content: str | bytes, name: str = "handover_0.json") -> Path:
    d = tmp / "comad"
    d.mkdir(parents=True, exist_ok=True)
    path = d / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    return path


def comad_raw(content: str | bytes, *names: str) -> Build:
    def build(tmp: Path):
        path = _comad_file(tmp, content() if callable(content) else content)
        return ["data", "info", str(path)], [path.name, *names]

    return build


def comad_edit(edit: Callable[[dict], object], *names: str) -> Build:
    """A case made by editing the parsed base episode (``edit`` returns a dict or text)."""

    def build(tmp: Path):
        data = comad_base()
        out = edit(data)
        text = out if isinstance(out, str) else json.dumps(data if out is None else out)
        path = _comad_file(tmp, text)
        return ["data", "info", str(path)], [path.name, *names]

    return build


def _first(d: dict) -> str:
    return next(iter(d))


def _set(person_frame_marker_coord, value):
    def edit(d):
        p, f, m, c = person_frame_marker_coord
        name = list(d)[p]
        if c is None:
            d[name][f][m] = value
        else:
            d[name][f][m][c] = value

    return edit


def _literal(value_text: str):
    """Replace the first coordinate of frame 1 of the first person by a raw JSON literal."""

    def edit(d):
        d[_first(d)][1][1][1] = "__HERE__"
        return json.dumps(d).replace('"__HERE__"', value_text)

    return edit


def _shift_person(dx: float, from_frame: int):
    def edit(d):
        name = _first(d)
        for f in range(from_frame, len(d[name])):
            for m in d[name][f]:
                if m != [0, 0, 0]:
                    m[0] += dx

    return edit


def _move_marker(marker: int, frame: int, offset):
    def edit(d):
        name = _first(d)
        d[name][frame][marker] = [a + b for a, b in zip(d[name][frame][marker], offset, strict=True)]

    return edit


COMAD_CASES: dict[str, Build] = {
    "comad:empty-file": comad_raw(b""),
    "comad:whitespace-only": comad_raw(b"  \n\t "),
    "comad:nul-bytes": comad_raw(b"\x00" * 64),
    "comad:binary-garbage": comad_raw(bytes(range(256)) * 4),
    "comad:top-level-list": comad_raw("[]"),
    "comad:top-level-empty-object": comad_raw("{}"),
    "comad:top-level-null": comad_raw("null"),
    "comad:top-level-number": comad_raw("1"),
    "comad:top-level-string": comad_raw('"frames"'),
    "comad:top-level-true": comad_raw("true"),
    "comad:truncated-10pct": comad_raw(lambda: comad_base_text()[: len(comad_base_text()) // 10]),
    "comad:truncated-50pct": comad_raw(lambda: comad_base_text()[: len(comad_base_text()) // 2]),
    "comad:truncated-last-byte": comad_raw(lambda: comad_base_text().rstrip()[:-1]),
    "comad:trailing-garbage": comad_raw(lambda: comad_base_text() + "]]"),
    "comad:invalid-utf8-in-name": comad_raw(lambda: comad_base_text().encode().replace(b'"', b'"\xff', 1)),
    "comad:utf32-with-garbage": comad_raw(lambda: comad_base_text().encode("utf-32")[:-2]),
    "comad:latin1-name": comad_raw(
        lambda: ('{"Jos\xe9": ' + comad_base_text()[comad_base_text().index("[") :]).encode("latin-1")
    ),
    "comad:deep-arrays": comad_raw('{"A": ' + "[" * 100_000 + "]" * 100_000 + "}"),
    "comad:deep-objects": comad_raw('{"A": ' + '{"a": ' * 5_000 + "1" + "}" * 5_000 + "}"),
    "comad:deep-frame": comad_edit(_set((0, 3, 2, None), [[[[0.1, 0.2, 0.3]]]])),
    "comad:frames-number": comad_edit(lambda d: d.__setitem__(_first(d), 5)),
    "comad:frames-object": comad_edit(lambda d: d.__setitem__(_first(d), {"0": []})),
    "comad:frames-empty": comad_edit(lambda d: {k: [] for k in d}),
    "comad:frames-string": comad_edit(lambda d: d.__setitem__(_first(d), "frames")),
    "comad:frame-24-markers": comad_edit(lambda d: d[_first(d)][5].pop()),
    "comad:frame-26-markers": comad_edit(lambda d: d[_first(d)][5].append([0.1, 0.1, 0.1])),
    "comad:frame-is-number": comad_edit(lambda d: d[_first(d)].__setitem__(5, 7)),
    "comad:marker-2-coords": comad_edit(_set((0, 2, 3, None), [0.1, 0.2])),
    "comad:marker-4-coords": comad_edit(_set((0, 2, 3, None), [0.1, 0.2, 0.3, 0.4])),
    "comad:marker-scalar": comad_edit(_set((0, 2, 3, None), 0.5)),
    "comad:marker-object": comad_edit(_set((0, 2, 3, None), {"x": 1})),
    "comad:coord-string": comad_edit(_set((0, 4, 1, 0), "0.5")),
    "comad:coord-true": comad_edit(_set((0, 4, 1, 0), True)),
    "comad:coord-false": comad_edit(_set((1, 4, 1, 2), False)),
    "comad:coord-null": comad_edit(_set((0, 4, 1, 0), None)),
    "comad:coord-list": comad_edit(_set((0, 4, 1, 0), [1.0])),
    "comad:coord-NaN": comad_edit(_literal("NaN")),
    "comad:coord-Infinity": comad_edit(_literal("Infinity")),
    "comad:coord-neg-Infinity": comad_edit(_literal("-Infinity")),
    "comad:coord-1e39-overflows-float32": comad_edit(_literal("1e39")),
    "comad:coord-1e400-overflows-float64": comad_edit(_literal("1e400")),
    "comad:coord-int-10e400": comad_edit(_literal("1" + "0" * 400)),
    "comad:coord-1e30": comad_edit(_literal("1e30"), "beyond 100 m"),
    "comad:coord-neg-1e30": comad_edit(_literal("-1e30")),
    "comad:coord-1e5-metres": comad_edit(_literal("100000.0")),
    "comad:coord-int-1e30": comad_edit(_literal(str(10**30))),
    "comad:persons-differ-in-length": comad_edit(lambda d: d[_first(d)].pop()),
    "comad:empty-person-name": comad_edit(
        lambda d: {("" if i == 0 else k): v for i, (k, v) in enumerate(d.items())}
    ),
    "comad:blank-person-name": comad_edit(
        lambda d: {("   " if i == 0 else k): v for i, (k, v) in enumerate(d.items())}
    ),
    "comad:person-named-twice": comad_edit(
        lambda d: "{" + ",".join(f'"{_first(d)}": {json.dumps(v)}' for v in d.values()) + "}"
    ),
    "comad:forearm-5-metres": comad_edit(_move_marker(13, 30, (5.0, 0.0, 0.0)), "bone"),
    "comad:person-teleports-10-m": comad_edit(_shift_person(10.0, 100), "faster"),
    "comad:one-marker-50-m-away": comad_edit(_move_marker(0, 60, (0.0, 50.0, 0.0))),
}

# ----------------------------------------------------------------------------- CMU cases


def cmu_amc(edit: Callable[[str], str | bytes], *names: str) -> Build:
    def build(tmp: Path):
        path = write_cmu(tmp, amc=edit(TOY_AMC))
        return ["data", "info", str(path)], [path.name, *names]

    return build


def cmu_asf(edit: Callable[[str], str], *names: str) -> Build:
    """A skeleton defect: the error names the skeleton, or the trial when the defect shows in its poses."""

    def build(tmp: Path):
        path = write_cmu(tmp, asf=edit(TOY_ASF))
        return ["data", "info", str(path)], [*names] if names else ["toy.asf"]

    return build


def _no_asf(tmp: Path):
    path = write_cmu(tmp)
    (path.parent / "toy.asf").unlink()
    return ["data", "info", str(path)], [path.name]


CMU_CASES: dict[str, Build] = {
    "cmu:amc-empty": cmu_amc(lambda t: ""),
    "cmu:amc-header-only": cmu_amc(lambda t: ":FULLY-SPECIFIED\n:DEGREES\n"),
    "cmu:amc-truncated-mid-frame": cmu_amc(lambda t: t[: t.rindex("lhumerus")]),
    "cmu:amc-frame-number-fraction": cmu_amc(lambda t: t.replace("\n2\n", "\n2.5\n")),
    "cmu:amc-value-word": cmu_amc(lambda t: t.replace("lhumerus 90", "lhumerus abc")),
    "cmu:amc-value-nan": cmu_amc(lambda t: t.replace("lhumerus 90", "lhumerus nan")),
    "cmu:amc-value-inf": cmu_amc(lambda t: t.replace("lhumerus 90", "lhumerus inf")),
    "cmu:amc-root-1e30": cmu_amc(lambda t: t.replace("root 5 10 -2", "root 1e30 10 -2")),
    "cmu:amc-root-1e308-overflows": cmu_amc(lambda t: t.replace("root 5 10 -2", "root 1e308 10 -2")),
    "cmu:amc-root-teleports": cmu_amc(lambda t: t.replace("root 5 10 -2", "root 200 10 -2"), "faster"),
    "cmu:amc-missing-bone": cmu_amc(
        lambda t: t.replace("2\nroot 0 10 0 0 0 0\nthorax 0 0 0\n", "2\nroot 0 10 0 0 0 0\n")
    ),
    "cmu:amc-unknown-bone": cmu_amc(lambda t: t.replace("lhumerus 90", "ltail 90")),
    "cmu:amc-too-many-values": cmu_amc(lambda t: t.replace("lhumerus 90", "lhumerus 90 20")),
    "cmu:amc-too-few-values": cmu_amc(lambda t: t.replace("rhumerus 90 0 90", "rhumerus 90")),
    "cmu:amc-frames-out-of-order": cmu_amc(lambda t: t.replace("\n3\n", "\n2\n")),
    "cmu:amc-binary": cmu_amc(lambda t: bytes(range(256))),
    "cmu:amc-utf16": cmu_amc(lambda t: t.encode("utf-16")),
    "cmu:asf-absent": _no_asf,
    "cmu:asf-empty": cmu_asf(lambda t: ""),
    "cmu:asf-length-unit-word": cmu_asf(lambda t: t.replace("length 0.45", "length abc")),
    "cmu:asf-no-bonedata": cmu_asf(lambda t: t[: t.index(":bonedata")] + t[t.index(":hierarchy") :]),
    "cmu:asf-hierarchy-unknown-bone": cmu_asf(lambda t: t.replace("lhumerus lradius", "lhumerus lwing")),
    "cmu:asf-unknown-dof": cmu_asf(lambda t: t.replace("dof rx\n", "dof rq\n")),
    "cmu:asf-direction-nan": cmu_asf(lambda t: t.replace("direction 1 0 0", "direction nan 0 0", 1)),
    "cmu:asf-direction-zero": cmu_asf(lambda t: t.replace("direction 1 0 0", "direction 0 0 0", 1)),
    "cmu:asf-length-inf": cmu_asf(lambda t: t.replace("length 5\n", "length inf\n", 1)),
    "cmu:asf-forearm-1e30": cmu_asf(lambda t: t.replace("length 4\n", "length 1e30\n", 1), "beyond"),
    "cmu:asf-forearm-2-m": cmu_asf(lambda t: t.replace("length 4\n", "length 45\n", 1), "bone"),
    "cmu:asf-needed-bone-absent": cmu_asf(
        lambda t: t.replace("name lradius", "name lforearm").replace("lhumerus lradius", "lhumerus lforearm")
    ),
}

# ----------------------------------------------------------------------------- BVH cases


def bvh(edit: Callable[[str], str | bytes], *names: str) -> Build:
    def build(tmp: Path):
        d = tmp / "bvh"
        d.mkdir(parents=True, exist_ok=True)
        path = d / "toy.bvh"
        out = edit(bvh_base_text())
        if isinstance(out, bytes):
            path.write_bytes(out)
        else:
            path.write_text(out, encoding="utf-8")
        return ["data", "info", str(path)], [path.name, *names]

    return build


def _deep_bvh(depth: int) -> str:
    s = "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\n"
    s += "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
    for i in range(depth):
        s += f"JOINT j{i}\n{{\nOFFSET 0 0.01 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n"
    s += "End Site\n{\nOFFSET 0 0.01 0\n}\n" + "}\n" * depth + "}\n"
    return s + "MOTION\nFrames: 1\nFrame Time: 0.0083333\n" + " ".join(["0"] * (6 + 3 * depth)) + "\n"


def _motion_row(text: str, k: int) -> tuple[list[str], int]:
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("Frame Time")) + 1
    return lines, start + k


def _edit_cell(row: int, col: int, value: str):
    def edit(text: str) -> str:
        lines, i = _motion_row(text, row)
        cells = lines[i].split()
        cells[col] = value
        lines[i] = " ".join(cells)
        return "\n".join(lines) + "\n"

    return edit


def _drop_cell(text: str) -> str:
    lines, i = _motion_row(text, 1)
    lines[i] = " ".join(lines[i].split()[:-1])
    return "\n".join(lines) + "\n"


BVH_CASES: dict[str, Build] = {
    "bvh:empty": bvh(lambda t: ""),
    "bvh:no-hierarchy-keyword": bvh(lambda t: t.replace("HIERARCHY", "HIERARCHIE")),
    "bvh:no-root": bvh(lambda t: t.replace("ROOT", "RUT", 1)),
    "bvh:unclosed-brace": bvh(
        lambda t: t[: t.index("MOTION")].rstrip().rstrip("}") + "\nMOTION" + t[t.index("MOTION") + 6 :]
    ),
    "bvh:extra-closing-brace": bvh(lambda t: t.replace("MOTION", "}\nMOTION")),
    "bvh:nested-300-deep": bvh(lambda t: _deep_bvh(300)),
    "bvh:nested-3000-deep": bvh(lambda t: _deep_bvh(3000)),
    "bvh:channel-count-word": bvh(lambda t: t.replace("CHANNELS 3", "CHANNELS x", 1)),
    "bvh:channel-count-fraction": bvh(lambda t: t.replace("CHANNELS 3", "CHANNELS 2.5", 1)),
    "bvh:unknown-channel": bvh(lambda t: t.replace("Zrotation", "Wrotation", 1)),
    "bvh:offset-word": bvh(lambda t: t.replace("OFFSET", "OFFSET a b c #", 1)),
    "bvh:offset-nan": bvh(lambda t: _replace_offset(t, "nan 0 0")),
    "bvh:offset-1e30": bvh(lambda t: _replace_offset(t, "0 1e30 0", k=1)),
    "bvh:frames-negative": bvh(lambda t: _set_line(t, "Frames:", "Frames: -1")),
    "bvh:frames-more-than-rows": bvh(lambda t: _set_line(t, "Frames:", "Frames: 10")),
    "bvh:frames-word": bvh(lambda t: _set_line(t, "Frames:", "Frames: many")),
    "bvh:frame-time-zero": bvh(lambda t: _set_line(t, "Frame Time", "Frame Time: 0")),
    "bvh:frame-time-negative": bvh(lambda t: _set_line(t, "Frame Time", "Frame Time: -0.01")),
    "bvh:frame-time-nan": bvh(lambda t: _set_line(t, "Frame Time", "Frame Time: nan")),
    "bvh:row-short": bvh(_drop_cell),
    "bvh:row-word": bvh(_edit_cell(1, 4, "abc")),
    "bvh:row-inf": bvh(_edit_cell(1, 4, "inf")),
    "bvh:row-nan": bvh(_edit_cell(2, 5, "nan")),
    "bvh:root-position-1e30": bvh(_edit_cell(1, 0, "1e30")),
    "bvh:root-teleports": bvh(_edit_cell(2, 0, "20000")),
    "bvh:duplicate-joint-name": bvh(lambda t: t.replace("JOINT RightShoulder", "JOINT LeftShoulder")),
    "bvh:needed-joint-absent": bvh(
        lambda t: t.replace("JOINT LeftForeArm", "JOINT LeftElbow"), "LeftForeArm"
    ),
    # The shoulder 2 m beside the back top; the arm (whose length gives the unit) stays as it is.
    "bvh:shoulder-2-m": bvh(lambda t: _replace_offset(t, "200.0 0 0", k=6), "bone"),
    "bvh:truncated-half": bvh(lambda t: t[: len(t) // 2]),
    "bvh:binary": bvh(lambda t: bytes(range(256)) * 3),
    "bvh:utf16": bvh(lambda t: t.encode("utf-16")),
}


def _replace_offset(text: str, new: str, k: int = 0) -> str:
    lines = text.splitlines()
    hits = [i for i, line in enumerate(lines) if line.strip().startswith("OFFSET")]
    i = hits[k]
    lines[i] = lines[i][: lines[i].index("OFFSET")] + "OFFSET " + new
    return "\n".join(lines) + "\n"


def _set_line(text: str, prefix: str, new: str) -> str:
    return "\n".join(new if line.startswith(prefix) else line for line in text.splitlines()) + "\n"


# ----------------------------------------------------------------------------- AMASS cases


def amass(**fields) -> Build:
    def build(tmp: Path):
        path, skel = write_amass(tmp, **fields)
        return ["data", "info", str(path), "--smpl-skeleton", str(skel)], [path.name]

    return build


def amass_file(content: bytes | Callable[[bytes], bytes]) -> Build:
    def build(tmp: Path):
        path, skel = write_amass(tmp)
        path.write_bytes(content(path.read_bytes()) if callable(content) else content)
        return ["data", "info", str(path), "--smpl-skeleton", str(skel)], [path.name]

    return build


def amass_skeleton(content: bytes | dict) -> Build:
    def build(tmp: Path):
        path, skel = write_amass(tmp)
        if isinstance(content, bytes):
            skel.write_bytes(content)
        else:
            with skel.open("wb") as fh:
                np.savez(fh, **content)
        return ["data", "info", str(path), "--smpl-skeleton", str(skel)], [skel.name]

    return build


def _no_skeleton(tmp: Path):
    path, _ = write_amass(tmp)
    return ["data", "info", str(path)], [path.name]


def _object_array() -> np.ndarray:
    arr = np.empty(2, dtype=object)
    arr[0], arr[1] = {"a": 1}, [1, 2]
    return arr


def _zip_without_arrays(data: bytes) -> bytes:
    import io

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("readme.txt", "not an array")
    return buf.getvalue()


def _npy_bytes(data: bytes) -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, np.zeros((6, 156)))
    return buf.getvalue()


AMASS_CASES: dict[str, Build] = {
    "amass:npy-not-npz": amass_file(_npy_bytes),
    "amass:text-file": amass_file(b"poses,trans\n1,2\n"),
    "amass:empty-file": amass_file(b""),
    "amass:truncated-zip": amass_file(lambda b: b[: len(b) // 2]),
    "amass:zip-without-arrays": amass_file(_zip_without_arrays),
    "amass:missing-poses": amass(poses=None),
    "amass:missing-trans": amass(trans=None),
    "amass:missing-frame-rate": amass(mocap_framerate=None),
    "amass:poses-1d": amass(poses=np.zeros(156)),
    "amass:poses-too-narrow": amass(poses=np.zeros((6, 10))),
    "amass:poses-zero-frames": amass(poses=np.zeros((0, 156)), trans=np.zeros((0, 3))),
    "amass:poses-nan": amass(poses=np.where(np.arange(156) == 50, np.nan, 0.0) * np.ones((6, 1))),
    "amass:trans-inf": amass(trans=np.array([[0, 0, 0]] * 5 + [[np.inf, 0, 0]], dtype=float)),
    "amass:trans-1e30": amass(trans=np.array([[0, 0, 0]] * 5 + [[1e30, 0, 0]], dtype=float)),
    "amass:trans-teleports": amass(trans=np.array([[0, 0, 0]] * 3 + [[90, 0, 0]] * 3, dtype=float)),
    "amass:trans-shape-mismatch": amass(trans=np.zeros((4, 3))),
    "amass:frame-rate-zero": amass(mocap_framerate=np.array(0.0)),
    "amass:frame-rate-negative": amass(mocap_framerate=np.array(-60.0)),
    "amass:frame-rate-nan": amass(mocap_framerate=np.array(np.nan)),
    "amass:frame-rate-string": amass(mocap_framerate=np.array("sixty")),
    "amass:poses-strings": amass(poses=np.array([["a"] * 156] * 6)),
    "amass:poses-object-pickle": amass(poses=_object_array()),
    "amass:no-skeleton-given": _no_skeleton,
    "amass:skeleton-garbage": amass_skeleton(b"garbage"),
    "amass:skeleton-no-joints": amass_skeleton({"parents": np.arange(24)}),
    "amass:skeleton-nan-joints": amass_skeleton({"J": np.full((24, 3), np.nan)}),
}

# ----------------------------------------------------------------------------- OptiTrack cases


def opti(edit: Callable[[Path], None], *names: str) -> Build:
    def build(tmp: Path):
        d = write_optitrack(tmp, edit)
        return ["data", "info", str(d)], list(names)

    return build


def _write(name: str, text: str | bytes):
    def edit(d: Path):
        path = d / name
        if isinstance(text, bytes):
            path.write_bytes(text)
        else:
            path.write_text(text)

    return edit


def _edit_opti_row(name: str, row: int, line: str):
    def edit(d: Path):
        path = d / name
        lines = path.read_text().splitlines()
        lines[row] = line
        path.write_text("\n".join(lines) + "\n")

    return edit


def _seg(seg: str, person: str = "giver") -> str:
    return f"{person}_{seg}_pose_saved.csv"


def _dir_for_file(d: Path):
    (d / _seg("ab")).unlink()
    (d / _seg("ab")).mkdir()


def _head_at_hip(d: Path):
    for person, dx in (("giver", 0.0), ("taker", 1.5)):
        (d / _seg("head", person)).write_text("\n".join([OPTI_HEADER, *opti_rows((dx, 0, 1.0))]) + "\n")


OPTI_CASES: dict[str, Build] = {
    "optitrack:needed-segment-bad-header": opti(
        _write(_seg("LHand"), "x,y,z,qx,qy,qz,qw\n0,0,0,0,0,0,1\n"), _seg("LHand"), "header"
    ),
    "optitrack:optional-segment-bad-header": opti(_write(_seg("ab"), "X;Y;Z\n0;0;0\n"), _seg("ab"), "header"),
    "optitrack:needed-segment-empty": opti(_write(_seg("neck"), ""), _seg("neck")),
    "optitrack:optional-segment-empty": opti(_write(_seg("chest", "taker"), ""), _seg("chest", "taker")),
    "optitrack:header-only": opti(_write(_seg("hip"), OPTI_HEADER + "\n"), _seg("hip")),
    "optitrack:row-6-columns": opti(_edit_opti_row(_seg("RFArm"), 3, "0,0,1,0,0,0"), _seg("RFArm")),
    "optitrack:row-8-columns": opti(_edit_opti_row(_seg("RFArm"), 3, "0,0,1,0,0,0,1,9"), _seg("RFArm")),
    "optitrack:malformed-number": opti(
        _edit_opti_row(_seg("LUArm"), 2, "0.1,zero,1.4,0,0,0,1"), _seg("LUArm")
    ),
    "optitrack:nan": opti(_edit_opti_row(_seg("LUArm"), 2, "nan,0,1.4,0,0,0,1"), _seg("LUArm")),
    "optitrack:inf": opti(_edit_opti_row(_seg("LUArm"), 2, "0.1,inf,1.4,0,0,0,1"), _seg("LUArm")),
    "optitrack:position-1e30": opti(_edit_opti_row(_seg("LHand", "taker"), 5, "1e30,0,1.4,0,0,0,1"), "opti"),
    "optitrack:hand-teleports": opti(_edit_opti_row(_seg("LHand", "taker"), 5, "60,0,1.4,0,0,0,1"), "opti"),
    "optitrack:object-1e30": opti(
        _write("baton_pose_saved.csv", OPTI_HEADER + "\n0,0,1,0,0,0,1\n" * 11 + "1e30,0,1,0,0,0,1\n"), "opti"
    ),
    "optitrack:files-differ-in-length": opti(_edit_opti_row(_seg("hip"), 12, ""), "opti"),
    "optitrack:needed-segment-absent": opti(lambda d: (d / _seg("RHand", "taker")).unlink(), "taker"),
    "optitrack:invalid-utf8": opti(
        _write(_seg("head"), (OPTI_HEADER + "\n0,0,1.5,0,0,0,1\n").encode() + b"\xff\xfe,0\n"), _seg("head")
    ),
    "optitrack:segment-is-a-directory": opti(_dir_for_file, _seg("ab")),
    "optitrack:head-at-hip": opti(_head_at_hip, "opti", "up axis"),
    "optitrack:bom-only": opti(_write(_seg("ab", "taker"), b"\xef\xbb\xbf"), _seg("ab", "taker")),
}

# ----------------------------------------------------------------------------- paths


def _path_case(make: Callable[[Path], Path], *names: str) -> Build:
    def build(tmp: Path):
        path = make(tmp)
        return ["data", "info", str(path)], [*names] if names else [path.name]

    return build


def _file_as_dir(tmp: Path) -> Path:
    (tmp / "plain.json").write_text("{}")
    return tmp / "plain.json" / "handover_0.json"


def _symlink_loop(tmp: Path) -> Path:
    os.symlink(tmp / "loop_b", tmp / "loop_a")
    os.symlink(tmp / "loop_a", tmp / "loop_b")
    return tmp / "loop_a"


def _dangling(tmp: Path) -> Path:
    os.symlink(tmp / "nowhere.json", tmp / "dangling.json")
    return tmp / "dangling.json"


def _empty_dir(tmp: Path) -> Path:
    (tmp / "empty").mkdir()
    return tmp / "empty"


def _unknown_files(tmp: Path) -> Path:
    d = tmp / "misc"
    d.mkdir()
    (d / "notes.txt").write_text("hello")
    (d / "image.png").write_bytes(b"\x89PNG")
    return d


def _suffix(name: str, content: str = "x") -> Callable[[Path], Path]:
    def make(tmp: Path) -> Path:
        (tmp / name).write_text(content)
        return tmp / name

    return make


def _two_formats(tmp: Path) -> Path:
    d = tmp / "mixed"
    d.mkdir()
    (d / "a.bvh").write_text(bvh_base_text())
    write_cmu(d)
    return d


def _dir_named_json(tmp: Path) -> Path:
    (tmp / "handover_9.json").mkdir()
    return tmp / "handover_9.json"


def _directory_with_symlink_loop(tmp: Path) -> Path:
    d = tmp / "looped"
    d.mkdir()
    os.symlink(d, d / "self")
    return d


PATH_CASES: dict[str, Build] = {
    "path:does-not-exist": _path_case(lambda t: t / "absent.json"),
    "path:file-used-as-directory": _path_case(_file_as_dir, "plain.json"),
    "path:symlink-loop": _path_case(_symlink_loop),
    "path:dangling-symlink": _path_case(_dangling),
    "path:empty-directory": _path_case(_empty_dir),
    "path:directory-of-unknown-files": _path_case(_unknown_files),
    "path:unknown-suffix": _path_case(_suffix("motion.txt")),
    "path:asf-without-motion": _path_case(_suffix("01.asf", TOY_ASF)),
    "path:annotation-file-as-episode": _path_case(_suffix("handover_transitions.json", "{}")),
    "path:optitrack-csv-as-file": _path_case(_suffix("giver_hip_pose_saved.csv", OPTI_HEADER + "\n")),
    "path:directory-of-two-formats": _path_case(_two_formats),
    "path:directory-named-like-an-episode": _path_case(_dir_named_json),
    "path:directory-holding-a-symlink-loop": _path_case(_directory_with_symlink_loop),
}

READER_CASES: dict[str, Build] = {
    **COMAD_CASES,
    **CMU_CASES,
    **BVH_CASES,
    **AMASS_CASES,
    **OPTI_CASES,
    **PATH_CASES,
}
