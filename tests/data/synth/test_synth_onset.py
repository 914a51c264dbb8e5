"""Generated handovers carry the onset cues real people give (bounds from the real KTH handover).

Real values (``manicast data compare`` on ``kth_handover_sample``, see docs/generator.md): onset AUC of
the history motion of all 7 joints 0.615; the same-side shoulder starts 0.33 and 0.51 s before the wrist
in the two large reaches; 18 % of 0.4 s histories have both wrists still. The generator before these
cues were added gave 0.558, 0.04 s and 31 % on these same three episodes (all three tests failed).

Inside the annotated handover windows alone (the fair match for the KTH clip, one handover) the real onset
AUC is 0.615 and the KTH taker starts to reach 0.08 s before the giver's carry (wrist onsets 1.84 and
1.92 s). Before the handover phases were made to flow into each other (second round), these three
episodes gave an AUC of 0.437 inside the windows (the test below failed); the receiver-onset test keeps
the measured KTH timing.
"""

from __future__ import annotations

import numpy as np
import pytest

from manicast.data.synth.forecastability import forecastability_statistics
from manicast.data.synth.generate import RELEASE_SPLITS, generate_episode, participants
from manicast.data.synth.realism import transition_segments

#: Real KTH handover onset AUC (all 7 joints) less 0.05: the tolerance for a single real clip.
MIN_ONSET_AUC = 0.615 - 0.05
#: Half the smallest real shoulder lead measured (0.33 s, the KTH taker), seconds.
MIN_SHOULDER_LEAD_S = 0.165
#: Real KTH still-history share (0.18) plus a margin.
MAX_STILL_SHARE = 0.25
#: Real KTH onset AUC (0.615) less 0.1: the tolerance for one real handover against three generated episodes.
MIN_TRANSITION_ONSET_AUC = 0.615 - 0.1
#: Real KTH receiver onset relative to the giver's carry onset, seconds, and the tolerance on the median.
KTH_RECEIVER_LAG_S = -0.08
RECEIVER_LAG_TOLERANCE_S = 0.25


@pytest.fixture(scope="module")
def handovers():
    people = participants(0)
    return [generate_episode("handover", i, people, 0) for i in RELEASE_SPLITS["handover"]["test"][:3]]


@pytest.fixture(scope="module")
def handover_stats(handovers):
    return forecastability_statistics([g.episode for g in handovers])["handover"]


def test_generated_handovers_have_an_onset_cue(handover_stats):
    assert handover_stats["onset_auc_all"] > MIN_ONSET_AUC


def test_the_shoulder_leads_the_wrist_as_in_real_reaches(handover_stats):
    assert handover_stats["shoulder_lead_p50"] > MIN_SHOULDER_LEAD_S
    assert handover_stats["trunk_lead_p50"] > 0.0


def test_generated_hands_are_rarely_still(handover_stats):
    assert handover_stats["still_history_share"] < MAX_STILL_SHARE


def test_handover_windows_carry_the_real_onset_cue(handovers):
    segments = transition_segments([g.episode for g in handovers])
    assert forecastability_statistics(segments)["all"]["onset_auc_all"] > MIN_TRANSITION_ONSET_AUC


def test_the_receiver_starts_with_the_givers_carry(handovers):
    lags = [
        e["receiver_notice_s"] - e["carry_s"] for g in handovers for e in g.events if e["kind"] == "handover"
    ]
    assert len(lags) >= 6
    assert abs(float(np.median(lags)) - KTH_RECEIVER_LAG_S) < RECEIVER_LAG_TOLERANCE_S
