"""Training-time augmentation: mirroring, scaling, rotation, playback speed, and their wiring."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from forecast_train_episodes import TINY_MODEL, corpus_episodes
from manicast.forecast.training import recipe_config, train
from manicast.forecast.training.augment import AugmentConfig, augment_batch, mirror_permutation
from manicast.forecast.training.data import at_speed, prepare_data
from manicast.skeleton import FORECAST_JOINTS

FAST = {"model": TINY_MODEL, "batch_size": 64, "eval_batch_size": 512}


def _batch(seed: int = 0, b: int = 32) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return torch.randn(b, 10, 7, 3, generator=g), torch.randn(b, 25, 7, 3, generator=g)


def test_mirror_permutation_swaps_left_and_right():
    perm = mirror_permutation()
    assert [FORECAST_JOINTS[i] for i in perm] == [
        "BackTop",
        "RShoulderBack",
        "LShoulderBack",
        "RElbowOut",
        "LElbowOut",
        "RWristOut",
        "LWristOut",
    ]
    with pytest.raises(ValueError, match="no mirror joint 'RHand'"):
        mirror_permutation(("BackTop", "LHand"))


def test_mirror_reflects_half_the_windows_and_is_an_involution():
    history, future = _batch()
    config = AugmentConfig(mirror=True)
    h1, f1 = augment_batch(history, future, config, torch.Generator().manual_seed(3))
    perm = mirror_permutation()
    flipped = history[:, :, perm] * torch.tensor([1.0, -1.0, 1.0])
    is_flipped = torch.tensor([torch.equal(h1[i], flipped[i]) for i in range(len(h1))])
    kept = torch.tensor([torch.equal(h1[i], history[i]) for i in range(len(h1))])
    assert bool((is_flipped ^ kept).all())  # every window is either mirrored or left as it is
    assert 5 < int(is_flipped.sum()) < 27  # about half of 32
    # history and future of a window are mirrored together
    f_flipped = future[:, :, perm] * torch.tensor([1.0, -1.0, 1.0])
    assert all(torch.equal(f1[i], f_flipped[i]) for i in range(len(f1)) if is_flipped[i])
    # mirroring twice gives the window back
    again = flipped[:, :, perm] * torch.tensor([1.0, -1.0, 1.0])
    assert torch.equal(again, history)
    assert h1.shape == history.shape and f1.shape == future.shape


def test_scale_multiplies_each_window_by_one_factor_in_range():
    history, future = _batch()
    h1, f1 = augment_batch(history, future, AugmentConfig(scale=0.1), torch.Generator().manual_seed(0))
    ratio_h = (h1 / history).reshape(len(h1), -1)
    ratio_f = (f1 / future).reshape(len(f1), -1)
    factor = ratio_h[:, :1]
    torch.testing.assert_close(ratio_h, factor.expand_as(ratio_h))
    torch.testing.assert_close(ratio_f, factor.expand_as(ratio_f))
    assert bool(((factor >= 0.9 - 1e-6) & (factor <= 1.1 + 1e-6)).all())
    assert float(factor.std()) > 0.01


def test_rotation_keeps_heights_and_distances():
    history, future = _batch()
    h1, f1 = augment_batch(history, future, AugmentConfig(rotate_deg=30.0), torch.Generator().manual_seed(0))
    torch.testing.assert_close(h1[..., 2], history[..., 2])
    torch.testing.assert_close(f1[..., 2], future[..., 2])
    torch.testing.assert_close(h1.norm(dim=-1), history.norm(dim=-1))
    angle_in = torch.atan2(history[:, 0, 0, 1], history[:, 0, 0, 0])
    angle_out = torch.atan2(h1[:, 0, 0, 1], h1[:, 0, 0, 0])
    turn = torch.remainder(angle_out - angle_in + np.pi, 2 * np.pi) - np.pi
    assert float(turn.abs().max()) <= np.radians(30.0) + 1e-5
    assert float(turn.abs().max()) > np.radians(5.0)


def test_sway_and_lean_move_the_body_but_not_the_last_observed_pose():
    history, future = _batch()
    for config in (AugmentConfig(sway_m=0.05), AugmentConfig(lean_deg=10.0)):
        h1, f1 = augment_batch(history, future, config, torch.Generator().manual_seed(0))
        torch.testing.assert_close(h1[:, -1], history[:, -1])  # zero at the last observed frame
        assert float((f1 - future).abs().max()) > 1e-3
        # one rigid motion per frame: distances between the joints of a frame are kept
        d0 = torch.cdist(future.flatten(0, 1), future.flatten(0, 1))
        d1 = torch.cdist(f1.flatten(0, 1), f1.flatten(0, 1))
        torch.testing.assert_close(d1, d0, atol=1e-4, rtol=1e-4)
    sway = augment_batch(history, future, AugmentConfig(sway_m=0.05), torch.Generator().manual_seed(0))[1]
    assert float((sway - future).norm(dim=-1).max()) <= 2 * 0.05 + 1e-5  # amplitude 5 cm, peak to peak 10


def test_no_augmentation_returns_the_batch_untouched():
    history, future = _batch()
    h1, f1 = augment_batch(history, future, AugmentConfig(), torch.Generator())
    assert h1 is history and f1 is future


@pytest.mark.parametrize(
    ("fields", "match"),
    [
        ({"scale": 0.6}, "scale must be in"),
        ({"rotate_deg": -1.0}, "rotate_deg must be in"),
        ({"speeds": (1.0,)}, "speeds must be distinct"),
        ({"speeds": (0.8, 0.8)}, "speeds must be distinct"),
        ({"speeds": (3.0,)}, "speeds must be distinct"),
        ({"mirror": 1}, "mirror must be a bool"),
        ({"sway_m": 0.6}, "sway_m must be in"),
        ({"lean_deg": 50.0}, "lean_deg must be in"),
    ],
)
def test_augment_config_rejects_bad_values(fields, match):
    with pytest.raises(ValueError, match=match):
        AugmentConfig(**fields)


def test_train_config_takes_augment_as_a_mapping_and_records_it():
    cfg = recipe_config("base", augment={"mirror": True, "speeds": [0.8, 1.25]}, **FAST)
    assert cfg.augment == AugmentConfig(mirror=True, speeds=(0.8, 1.25))
    assert cfg.to_dict()["augment"] == {
        "mirror": True,
        "scale": 0.0,
        "rotate_deg": 0.0,
        "speeds": [0.8, 1.25],
        "sway_m": 0.0,
        "lean_deg": 0.0,
    }
    assert recipe_config("base").augment == AugmentConfig()
    with pytest.raises(ValueError, match="TrainConfig.AugmentConfig: unknown field 'flip'"):
        recipe_config("base", augment={"flip": True})


def test_playback_speed_rescales_rate_and_transitions():
    from forecast_train_episodes import make_episode

    ep = make_episode(0, transitions=((3.0, 8.0),))
    fast = at_speed([ep], 1.25)[0]
    assert fast.rate_hz == pytest.approx(150.0)
    assert (fast.transitions[0].start_s, fast.transitions[0].end_s) == pytest.approx((2.4, 6.4))
    assert fast.persons["A"].positions is ep.persons["A"].positions  # same frames, no copy
    assert fast.metadata["playback_speed"] == 1.25 and "playback_speed" not in ep.metadata


def test_speeds_add_training_windows_only():
    episodes = corpus_episodes()
    plain = prepare_data(recipe_config("base", **FAST), episodes)
    more = prepare_data(recipe_config("base", augment={"speeds": [0.8, 1.25]}, **FAST), episodes)
    n = len(plain.train)
    # 0.8x lasts 1.25 times as long, 1.25x 0.8 times (up to the window length at each end)
    assert len(more.train) == pytest.approx(n * (1 + 1.25 + 0.8), rel=0.05)
    assert len(more.val) == len(plain.val)
    np.testing.assert_array_equal(more.train.history[:n], plain.train.history)
    np.testing.assert_array_equal(more.val.history, plain.val.history)


def test_augmented_run_is_deterministic_and_differs_from_plain(tmp_path):
    aug = {"mirror": True, "scale": 0.1, "rotate_deg": 10.0}
    cfg = recipe_config("base", epochs=1, steps_per_epoch=4, augment=aug, **FAST)
    runs = [
        train(cfg, corpus_episodes(), tmp_path / "a"),
        train(cfg, corpus_episodes(), tmp_path / "b"),
        train(dataclasses.replace(cfg, augment=None), corpus_episodes(), tmp_path / "c"),
    ]
    weights = [torch.cat([p.flatten() for p in r.model.state_dict().values()]) for r in runs]
    assert torch.equal(weights[0], weights[1])
    assert not torch.equal(weights[0], weights[2])
