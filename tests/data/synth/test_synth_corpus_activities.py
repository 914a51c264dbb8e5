"""The corpus generator's activity scripts: one per scheduled kind, found by name."""

import numpy as np

from manicast.data.synth.anthropometry import Person
from manicast.data.synth.corpus import ACTIVITIES, ACTIVITY_SCRIPTS, _activity, _Subject


def test_every_scheduled_kind_but_pause_has_a_script():
    assert set(ACTIVITY_SCRIPTS) == set(ACTIVITIES) - {"pause"}


def test_an_unknown_kind_is_a_pause():
    ends = []
    for kind in ("pause", "no_such_activity"):
        rng = np.random.default_rng(11)
        ends.append(_activity(_Subject(Person.sample("S", rng), rng), kind, 1.0))
    assert ends[0] == ends[1] and 1.3 <= ends[0] <= 3.0
