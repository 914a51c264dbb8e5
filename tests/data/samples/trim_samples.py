"""How the C3D fixture here was cut from its upstream file (kept for the record; tests do not run it).

Usage::

    python tests/data/samples/trim_samples.py UPSTREAM/Movement_trial.c3d tests/data/samples/

``Movement_trial.c3d`` of pyCGM (``SampleData/Test_Files/``, MIT) is a Vicon Nexus 2.6 Plug-in
Gait walking trial: 239 points (markers and model outputs), analog channels and force plates,
2.1 MB. The fixture keeps its 39 skin markers, its 7 unlabelled trajectories that have gaps, and
every frame (323 at 120 Hz, first frame 695), residuals (gaps) included, and the TRIAL, SUBJECTS
and MANUFACTURER groups (integer parameters stored as float, as ezc3d writes them). It drops the
(empty) EVENT groups, the model outputs (angles, forces, moments, powers, segment axes), the other
unlabelled points, the analog channels, the force plates and the PROCESSING group. Point values and
residuals are copied untouched (float32).
"""

from __future__ import annotations

import sys
from pathlib import Path

import ezc3d
import numpy as np

#: The Plug-in Gait skin markers of the trial.
MARKERS = (
    "LFHD", "RFHD", "LBHD", "RBHD", "C7", "T10", "CLAV", "STRN", "RBAK",
    "LSHO", "LUPA", "LELB", "LFRM", "LWRA", "LWRB", "LFIN",
    "RSHO", "RUPA", "RELB", "RFRM", "RWRA", "RWRB", "RFIN",
    "LASI", "RASI", "LPSI", "RPSI", "LTHI", "LKNE", "LTIB", "LANK", "LHEE", "LTOE",
    "RTHI", "RKNE", "RTIB", "RANK", "RHEE", "RTOE",
)  # fmt: skip
#: Unlabelled trajectories of the trial that have gaps (negative residuals): 7 to 316 of 323 frames.
UNLABELLED = ("*127", "*145", "*152", "*153", "*154", "*155", "*156")


def _plain(value: object) -> object:
    """A parameter value in a type ezc3d's writer takes (it stores numbers as float, as for lists)."""
    return np.asarray(value, dtype=np.float64) if isinstance(value, np.ndarray) else value


def trim(upstream: Path, out_dir: Path) -> Path:
    """Write the trimmed copy of ``upstream`` into ``out_dir``; returns its path."""
    src = ezc3d.c3d(str(upstream))
    labels = [s.strip() for s in src["parameters"]["POINT"]["LABELS"]["value"]]
    kept = (*MARKERS, *UNLABELLED)
    keep = [labels.index(m) for m in kept]
    out = ezc3d.c3d()
    for group in ("TRIAL", "SUBJECTS", "MANUFACTURER"):
        for name, param in src["parameters"][group].items():
            if name != "__METADATA__":
                out.add_parameter(group, name, _plain(param["value"]), param["description"])
    point = src["parameters"]["POINT"]
    for name in ("RATE", "UNITS", "X_SCREEN", "Y_SCREEN", "MOVIE_DELAY"):
        out.add_parameter("POINT", name, _plain(point[name]["value"]))
    out["parameters"]["POINT"]["LABELS"]["value"] = list(kept)
    out["parameters"]["POINT"]["DESCRIPTIONS"]["value"] = [point["DESCRIPTIONS"]["value"][i] for i in keep]
    out["header"]["points"]["first_frame"] = src["header"]["points"]["first_frame"]
    out["data"]["points"] = np.asarray(src["data"]["points"])[:, keep]
    meta = src["data"]["meta_points"]
    out["data"]["meta_points"] = {
        "residuals": np.asarray(meta["residuals"])[:, keep],
        "camera_masks": np.asarray(meta["camera_masks"])[:, keep],
    }
    path = out_dir / upstream.name
    out.write(str(path))
    return path


if __name__ == "__main__":
    print(trim(Path(sys.argv[1]), Path(sys.argv[2])))
