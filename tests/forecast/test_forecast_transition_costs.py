"""C_max by task name: the registry of ``forecast/transition_costs.py`` (the functions' own answers are in
``test_forecast_train.py``)."""

from __future__ import annotations

import numpy as np
import pytest

from forecast_train_episodes import make_episode
from manicast import world
from manicast.conventions import TASK_NAMES
from manicast.data.windows import WindowConfig, make_window_set
from manicast.forecast.transition_costs import (
    CMAX_FACTORIES,
    TransitionCostConfig,
    cost_transitions,
    handover_cmax,
    register_cmax,
    stirring_cmax,
    table_setting_cmax,
    task_cmax,
    unregister_cmax,
)


@pytest.fixture(scope="module")
def windows():
    episode = make_episode(2, task="reactive_stirring", persons=("A",), transitions=())
    return make_window_set([episode], WindowConfig(stride=5))


def test_every_comad_task_has_a_cmax_by_name():
    assert tuple(CMAX_FACTORIES)[: len(TASK_NAMES)] == TASK_NAMES
    with pytest.raises(ValueError, match="transitions=cost: task: expected one of .*found 'juggling'"):
        task_cmax("juggling", TransitionCostConfig())


def test_the_registry_gives_the_functions_with_the_configs_settings(windows):
    config = TransitionCostConfig(pot_radius_m=0.3, pot_softness_m=0.02)
    got = task_cmax("reactive_stirring", config)(windows)
    want = stirring_cmax(windows, world.POT_CENTER, 0.3, 0.02)  # default pot: the world frame's
    np.testing.assert_array_equal(got, want)
    pot = (0.2, 0.1, 0.9)
    moved = task_cmax("reactive_stirring", TransitionCostConfig(pot_position_m=pot))(windows)
    np.testing.assert_array_equal(moved, stirring_cmax(windows, pot))
    np.testing.assert_array_equal(task_cmax("handover", config)(windows), handover_cmax(windows))
    np.testing.assert_array_equal(task_cmax("table_setting", config)(windows), table_setting_cmax(windows))


def test_a_registered_cmax_ranks_that_tasks_windows(windows):
    def latest(config: TransitionCostConfig):
        return lambda w: w.time_s.astype(np.float64)  # a toy C_max: later windows cost more

    register_cmax("toy", latest)
    try:
        with pytest.raises(ValueError, match="already has C_max latest"):
            register_cmax("toy", lambda config: handover_cmax)
        toy = windows.subset(np.arange(len(windows)))
        toy.task[:] = "toy"
        mask = cost_transitions(toy, TransitionCostConfig(delta_percent=20.0))
        assert mask.any() and toy.time_s[mask].min() > toy.time_s[~mask].max()
        assert 0.2 <= mask.mean() <= 0.25
    finally:
        unregister_cmax("toy")
    assert "toy" not in CMAX_FACTORIES
    with pytest.raises(ValueError, match="not a registered extra task"):
        unregister_cmax("handover")
