"""Shared fixtures: the read-only reference data in ``../shared/data`` (skip cleanly if absent).

``tests/`` mirrors ``src/manicast/`` (``tests/<part>/test_<part>_<module>.py``). Test modules share
helpers by module name (e.g. ``from test_data_comad import make_episode``): every test file name is
unique, and each test folder is put on ``sys.path`` here so such an import works from any folder.

``MANICAST_TORCH_DETERMINISTIC=1`` runs the whole session with
``torch.use_deterministic_algorithms(True)`` (an operation without a deterministic implementation then
raises instead of running). Tests must pass with it on and off, with any ``OMP_NUM_THREADS`` and
``ATEN_CPU_CAPABILITY`` (see ``test_behaviour_unchanged.py`` for how the golden numbers stay
independent of the CPU).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
for _folder in sorted({p.parent for p in TESTS.rglob("test_*.py")} | {TESTS}, reverse=True):
    if str(_folder) not in sys.path:
        sys.path.insert(0, str(_folder))

if os.environ.get("MANICAST_TORCH_DETERMINISTIC") == "1":
    import torch

    torch.use_deterministic_algorithms(True)

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO_ROOT.parent / "shared" / "data"


def _shared(sub: str) -> Path:
    path = SHARED_DATA / sub
    if not path.exists():
        pytest.skip(f"reference data {path} is absent (it lives in ../shared/data beside the repo)")
    return path


@pytest.fixture
def comad_annotations() -> Path:
    """The real CoMaD annotation files (transitions, metadata, splits, mapping)."""
    return _shared("comad_annotations")


@pytest.fixture
def cmu_mocap() -> Path:
    """Real CMU ASF/AMC trials (subjects 01 and 03)."""
    return _shared("cmu_mocap/asfamc")


@pytest.fixture
def kth_handover() -> Path:
    """One real two-person OptiTrack baton handover (one CSV per segment, 120 Hz)."""
    return _shared("kth_handover_sample")
