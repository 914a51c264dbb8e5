"""Shared fixtures: the read-only reference data in ``../shared/data`` (skip cleanly if absent)."""

from __future__ import annotations

from pathlib import Path

import pytest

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
