"""The pre-training corpus: its repertoire, its statistics against real motion, determinism.

The bounds below are the real values measured on the shared data (CMU subjects 01 and 03, the KTH
handover) with the same statistics; ``test_real_reference_values`` re-measures them when
``../shared/data`` is present, so a change of a reader or a statistic cannot leave them stale.
"""

from __future__ import annotations

import numpy as np
import pytest

from manicast.conventions import MOCAP_RATE_HZ as RATE_HZ
from manicast.data.io import read_episodes
from manicast.data.synth.anthropometry import Person
from manicast.data.synth.corpus import ACTIVITIES, _activity, _Subject, corpus_episode
from manicast.data.synth.corpus_stats import whole_body_statistics
from manicast.data.synth.forecastability import forecastability_statistics
from manicast.data.synth.realism import realism_statistics

#: Real reference values (docs/corpus.md): CMU 01+03 pooled unless named, KTH = the handover sample.
REAL = {
    "cmu03_waist_speed_p90": 0.958,  # m/s, walking on uneven terrain
    "cmu_waist_speed_p90": 1.019,
    "cmu03_backtop_rise_1s_p50": 0.093,  # m
    "cmu_backtop_rise_1s_p99": 0.610,
    "cmu01_wrist_above_shoulder_share": 0.352,
    "kth_wrist_speed_body_p95": 0.449,  # m/s
    "cmu_wrist_speed_body_p95": 1.597,
    "cmu_wrist_speed_body_p99": 2.541,
    "cmu_wrist_accel_body_p95": 10.20,  # m/s^2
    "cmu_reach_peak_speed_p90": 2.559,  # m/s
    "kth_onset_auc_all": 0.615,
    "cmu_onset_auc_all": 0.826,
}
#: Comfortable adult walking speed, upper end (Bohannon 1997), m/s.
COMFORTABLE_GAIT_MAX = 1.46


@pytest.fixture(scope="module")
def corpus():
    """Six one-minute corpus episodes (seed 0): six people, 6 minutes of motion."""
    return [corpus_episode(i, 0) for i in range(6)]


@pytest.mark.parametrize("kind", list(ACTIVITIES))
def test_every_activity_moves_the_body(kind):
    rng = np.random.default_rng([7, len(kind)])
    subject = _Subject(Person.sample("S", rng), rng)
    end = _activity(subject, kind, 0.5)
    assert 0.5 < end < 40.0, (kind, end)
    rendered = subject.actor.render(int((end + 1.0) * RATE_HZ), RATE_HZ)
    markers = rendered.markers
    assert np.isfinite(markers).all()
    travel = np.linalg.norm(markers - markers[:1], axis=-1).max()
    assert travel > (0.02 if kind == "pause" else 0.08), (kind, travel)


def test_schedule_holds_the_repertoire(corpus):
    seen = {kind for ep in corpus for kind, _, _ in ep.metadata["activities"]}
    common = {k for k, w in ACTIVITIES.items() if w >= 0.05}
    assert common <= seen, common - seen
    for ep in corpus:
        spans = ep.metadata["activities"]
        assert all(0.0 <= a <= b <= ep.duration_s + 1e-6 for _, a, b in spans)
    share = {}
    for ep in corpus:
        for kind, a, b in ep.metadata["activities"]:
            share[kind] = share.get(kind, 0.0) + (b - a)
    total = sum(share.values())
    assert 0.2 < share["walk"] / total < 0.6  # locomotion: the largest single part, as in AMASS


def test_whole_body_statistics_fall_in_the_real_ranges(corpus):
    s = whole_body_statistics(corpus)
    # Walking at human speeds: as fast as CMU's walkers at p90, never beyond comfortable gait.
    assert 0.8 * REAL["cmu03_waist_speed_p90"] < s["waist_speed_p90"] < COMFORTABLE_GAIT_MAX
    assert 0.15 < s["locomotion_share"] < 0.6
    # Vertical whole-body motion (squats, climbing, uneven ground) is there, but rarely as large as CMU's.
    assert 0.2 < s["backtop_rise_1s_p99"] < REAL["cmu_backtop_rise_1s_p99"]
    assert s["backtop_rise_1s_p50"] < REAL["cmu03_backtop_rise_1s_p50"]
    # Raised arms: some, at most as often as the playground subject.
    assert 0.05 < s["wrist_above_shoulder_share"] < REAL["cmu01_wrist_above_shoulder_share"]


def test_wrist_statistics_fall_between_kth_and_cmu(corpus):
    s = realism_statistics(corpus)
    assert (
        REAL["kth_wrist_speed_body_p95"] < s["wrist_speed_body_p95"] < 1.1 * REAL["cmu_wrist_speed_body_p95"]
    )
    assert s["wrist_speed_body_p99"] < 1.1 * REAL["cmu_wrist_speed_body_p99"]
    assert s["wrist_accel_body_p95"] < 1.1 * REAL["cmu_wrist_accel_body_p95"]
    assert s["reach_peak_speed_p90"] < 1.1 * REAL["cmu_reach_peak_speed_p90"]


def test_onset_predictability_falls_between_kth_and_cmu(corpus):
    s = forecastability_statistics(corpus)["all"]
    assert REAL["kth_onset_auc_all"] < s["onset_auc_all"] < REAL["cmu_onset_auc_all"]
    assert 0.05 < s["trunk_lead_p50"] < 0.4  # KTH 0.09 s, CMU 01 0.375 s


def test_corpus_is_deterministic_per_seed():
    a, b = corpus_episode(2, 5, duration_s=8.0), corpus_episode(2, 5, duration_s=8.0)
    c = corpus_episode(2, 6, duration_s=8.0)
    pa, pb, pc = (next(iter(ep.persons.values())).positions for ep in (a, b, c))
    np.testing.assert_array_equal(pa, pb)
    assert a.metadata["activities"] == b.metadata["activities"]
    assert not np.allclose(pa, pc)


def test_real_reference_values(cmu_mocap, kth_handover):
    cmu = list(read_episodes(cmu_mocap))
    kth = list(read_episodes(kth_handover))
    s01 = [ep for ep in cmu if ep.metadata["subject"] == "01"]
    s03 = [ep for ep in cmu if ep.metadata["subject"] == "03"]
    wb = {
        "cmu": whole_body_statistics(cmu),
        "01": whole_body_statistics(s01),
        "03": whole_body_statistics(s03),
    }
    rs = {"cmu": realism_statistics(cmu), "kth": realism_statistics(kth)}
    measured = {
        "cmu03_waist_speed_p90": wb["03"]["waist_speed_p90"],
        "cmu_waist_speed_p90": wb["cmu"]["waist_speed_p90"],
        "cmu03_backtop_rise_1s_p50": wb["03"]["backtop_rise_1s_p50"],
        "cmu_backtop_rise_1s_p99": wb["cmu"]["backtop_rise_1s_p99"],
        "cmu01_wrist_above_shoulder_share": wb["01"]["wrist_above_shoulder_share"],
        "kth_wrist_speed_body_p95": rs["kth"]["wrist_speed_body_p95"],
        "cmu_wrist_speed_body_p95": rs["cmu"]["wrist_speed_body_p95"],
        "cmu_wrist_speed_body_p99": rs["cmu"]["wrist_speed_body_p99"],
        "cmu_wrist_accel_body_p95": rs["cmu"]["wrist_accel_body_p95"],
        "cmu_reach_peak_speed_p90": rs["cmu"]["reach_peak_speed_p90"],
        "kth_onset_auc_all": forecastability_statistics(kth)["all"]["onset_auc_all"],
        "cmu_onset_auc_all": forecastability_statistics(cmu)["all"]["onset_auc_all"],
    }
    for key, value in measured.items():
        assert value == pytest.approx(REAL[key], rel=0.01), key
