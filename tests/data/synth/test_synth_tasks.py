"""The generator's episode scripts: one per task, found by name, deterministic for a random stream."""

import numpy as np
import pytest

from manicast.conventions import TASK_NAMES
from manicast.data.synth.generate import generate_episode, participants
from manicast.data.synth.mocap import MocapNoise
from manicast.data.synth.tasks import EPISODE_SCRIPTS

EVENT_KINDS = {
    "reactive_stirring": {"pot_reach", "aborted_reach"},
    "handover": {"handover", "aborted_reach"},
    "table_setting": {"move_object", "yield"},
}

MAIN_EVENT = {"reactive_stirring": "pot_reach", "handover": "handover", "table_setting": "move_object"}


def test_every_task_has_one_script():
    assert tuple(EPISODE_SCRIPTS) == TASK_NAMES


@pytest.mark.parametrize("task", TASK_NAMES)
def test_generate_episode_runs_the_tasks_script(task):
    people = participants(0)
    seed, index = 0, 1
    made = generate_episode(task, index, people, seed, quick=True)
    rng = np.random.default_rng([seed, TASK_NAMES.index(task) + 1, index])
    role = int(rng.integers(2))
    again = EPISODE_SCRIPTS[task](
        people, f"{task}_{index}", rng, human_index=role, noise=MocapNoise(), quick=True
    )
    assert made.events == again.events
    for name, track in made.episode.persons.items():
        np.testing.assert_array_equal(track.positions, again.episode.persons[name].positions)


@pytest.mark.parametrize("task", TASK_NAMES)
def test_scripts_events_and_windows_are_consistent(task):
    g = generate_episode(task, 2, participants(3), 3, quick=False)
    duration = g.episode.duration_s
    assert {e["kind"] for e in g.events} <= EVENT_KINDS[task]
    assert any(e["kind"] == MAIN_EVENT[task] for e in g.events)
    if task != "table_setting":  # table setting is one transition as long as the episode
        for w in g.episode.transitions:
            assert 0.0 <= w.start_s < w.end_s <= np.floor(duration)
    if task == "handover":
        for e in (e for e in g.events if e["kind"] == "handover"):
            assert e["onset_s"] <= e["grasp_s"] <= e["carry_s"] < e["transfer_s"] < e["giver_back_s"]
            assert e["direction"] in ("ltr", "rtl") and e["giver_hand"] in "LR"
    if task == "reactive_stirring":
        for e in (e for e in g.events if e["kind"] == "pot_reach"):
            assert e["onset_s"] <= e["go_s"] < e["arrive_s"] <= e["leave_s"] < e["back_s"]
            assert e["stirrer_react_s"] < e["stirrer_resume_s"]
    if task == "table_setting":
        [whole] = g.episode.transitions
        assert whole.start_s == 0.0 and whole.end_s == pytest.approx(duration)
        for e in (e for e in g.events if e["kind"] == "move_object"):
            assert e["start_s"] <= e["pick_s"] < e["place_s"] and e["hand"] in ("L", "R")
