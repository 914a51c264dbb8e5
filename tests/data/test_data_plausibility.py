"""Plausibility limits: real recordings pass, absurd values are errors naming where, limits configurable."""

from __future__ import annotations

import math

import numpy as np
import pytest

from manicast.data import DataError, Episode, PersonTrack
from manicast.data.comad import write_comad_episode
from manicast.data.io import read_episodes
from manicast.data.plausibility import (
    DEFAULT_LIMITS,
    PlausibilityLimits,
    check_episode,
    current_limits,
    using_limits,
)
from manicast.data.synth.generate import generate_episode, participants
from manicast.skeleton import COMAD_MARKERS


def _episode() -> Episode:
    ep = generate_episode("handover", 0, participants(0), 0, quick=True).episode
    persons = {
        n: PersonTrack(t.positions[:120].copy(), t.missing[:120].copy()) for n, t in ep.persons.items()
    }
    return Episode(persons=persons, joint_names=ep.joint_names, rate_hz=120.0, name="e", source="e.json")


def test_real_recordings_pass_the_default_limits(cmu_mocap, kth_handover):
    for path in (cmu_mocap, kth_handover):
        episodes = read_episodes(path)
        assert episodes and all(
            np.isfinite(t.positions).all() for ep in episodes for t in ep.persons.values()
        )


def test_generated_data_passes_the_default_limits():
    check_episode(_episode())


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda p: p.__setitem__((5, 2, 0), np.nan), r"frame 5 joint .*: position must be finite"),
        (lambda p: p.__setitem__((5, 2, 1), 1e30), r"frame 5 joint .*beyond 100 m"),
        (lambda p: p.__setitem__((9, COMAD_MARKERS.index("LWristOut"), 0), 3.0), r"bone LElbowOut-LWristOut"),
        (
            lambda p: p.__setitem__((slice(60, None), slice(None), 0), p[60:, :, 0] + 5.0),
            r"frames 59-60 .*faster",
        ),
    ],
)
def test_each_limit_is_an_error_naming_the_place(edit, match):
    ep = _episode()
    name = ep.person_names[0]
    pos = ep.persons[name].positions
    ep.persons[name].missing[:] = False
    edit(pos)
    with pytest.raises(DataError, match=match) as err:
        check_episode(ep)
    assert str(err.value).startswith(f"e.json: person {name!r}")


def test_missing_non_finite_values_are_never_returned():
    ep = _episode()
    track = ep.persons[ep.person_names[0]]
    track.positions[3, 4] = np.nan
    track.missing[3, 4] = True
    check_episode(ep)
    assert np.isfinite(track.positions).all() and track.missing[3, 4]


def test_limits_are_configurable(tmp_path):
    ep = _episode()
    ep.task, ep.name = "handover", "handover_0"
    name = ep.person_names[0]
    ep.persons[name].positions[10:, :, 0] += 0.5  # a 0.5 m jump in one frame: 60 m/s
    ep.persons[name].missing[:] = False
    path = write_comad_episode(ep, tmp_path / "handover_0.json", decimals=4)
    read_episodes(path)  # within the default 340 m/s
    with pytest.raises(DataError, match="faster than 30 m/s"):
        read_episodes(path, plausibility=PlausibilityLimits(max_speed_m_s=30.0), cache=False)
    with using_limits(PlausibilityLimits(max_speed_m_s=30.0)):
        assert current_limits().max_speed_m_s == 30.0
        with pytest.raises(DataError):
            read_episodes(path)
    assert current_limits() == DEFAULT_LIMITS
    assert math.isinf(PlausibilityLimits.off().max_bone_m)
    with pytest.raises(ValueError, match="max_bone_m"):
        PlausibilityLimits(max_bone_m=0.0)
