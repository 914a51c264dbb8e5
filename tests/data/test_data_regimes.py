"""Regimes of windows: the partner's waist speed over the window, locomotion vs in place."""

from __future__ import annotations

import numpy as np
import pytest
from bvh_styles import UNITS, write_style_bvh

from manicast.data.io import read_episodes
from manicast.data.regimes import LOCOMOTION_MIN_SPEED_M_S, regime_masks, window_waist_speed
from manicast.data.windows import WindowConfig, make_window_set


@pytest.mark.parametrize("resample", ["nearest", "linear"])
def test_waist_speed_is_the_net_horizontal_speed_over_the_window(tmp_path, resample):
    for name, speed in (("walk", 1.2), ("still", 0.0), ("slow", 0.2)):
        write_style_bvh(tmp_path / f"{name}.bvh", "lafan1", unit_m=UNITS["cm"], frames=90, walk_m_s=speed)
    episodes = read_episodes(tmp_path)  # sorted: slow, still, walk
    windows = make_window_set(episodes, WindowConfig(stride=3, resample=resample))
    got = window_waist_speed(windows, episodes)
    expected = np.array([0.2, 0.0, 1.2])[windows.episode]
    np.testing.assert_allclose(got, expected, atol=2e-3)  # the turning root does not move the waist
    masks = regime_masks(got)
    assert masks["locomotion"].sum() == (windows.episode == 2).sum()
    assert not (masks["locomotion"] & masks["in_place"]).any()
    assert 0.2 < LOCOMOTION_MIN_SPEED_M_S < 1.2
    with pytest.raises(ValueError, match="windows come from episodes"):
        window_waist_speed(windows, episodes[::-1])
