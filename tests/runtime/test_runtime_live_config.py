"""One config for a live run: every ``manicast run --set`` key takes effect or is refused by name.

Before, ``--set`` went to a planner config the live loop did not read (``--set
clock.mpc_rate_hz=25`` was accepted and the run still ticked at 50 Hz). Here every leaf key of
:class:`~manicast.runtime.live.LiveConfig` is set through the CLI's own path
(:func:`manicast.cli.run.live_config`) to a changed value; it must either be refused with its
name, or reach the object of the opened run that reads it (the planner's config for
``planner.mpc.*``, the watchdog's for ``safety.*``, the history's rate, the periods of the
planner, watchdog and arm, else the :class:`~manicast.runtime.live.LiveRun`'s own config). Three
keys that were silently ignored are checked by what the run does.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np
import pytest

from manicast.cli import build_parser, main
from manicast.cli.run import live_config
from manicast.data.comad import write_comad_episode
from manicast.data.synth.generate import generate_episode, participants
from manicast.runtime.live import LIVE_UNUSED, LiveConfig
from manicast.runtime.session import RunSpec, close_run, open_run

#: Keys whose changed value (:func:`_changed`) the config itself refuses as a bad value, named.
INVALID_CHANGE = {"planner.alpha"}  # needs calibrations


@pytest.fixture(scope="module")
def stirring(tmp_path_factory):
    episode = generate_episode("reactive_stirring", 0, participants(0), 0, quick=True).episode
    return write_comad_episode(episode, tmp_path_factory.mktemp("liveconfig") / "stirring_0.json")


def _leaves(obj: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """``(dotted key, value)`` of every settable leaf of a nested config."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            if f.init:
                yield from _leaves(getattr(obj, f.name), f"{prefix}{f.name}.")
    elif isinstance(obj, Mapping):
        for name, value in obj.items():
            yield from _leaves(value, f"{prefix}{name}.")
    else:
        yield prefix[:-1], obj


_OTHER_TEXT = {
    "repeat": "null",
    "halton": "sobol",
    "fine": "coarse",
    "coarse": "fine",
    "cpu": "auto",
    "float32": "float64",
    "aci": "quantile",
    "per_step": "horizon",
    "marginal": "whole_horizon",
}


#: Keys whose text value another key shares with a different choice of values.
_OTHER_TEXT_BY_KEY = {
    "planner.mpc.rollout": "torch",
    "planner.mpc.transfers": "packed",
    "sizing.mode": "check",  # measures the (small default) size once
    "sizing.ladder": "200x20,48x10",
}


def _changed(key: str, value: Any) -> str:
    """A valid, different value for ``key`` as ``--set`` text."""
    if key in _OTHER_TEXT_BY_KEY:
        return _OTHER_TEXT_BY_KEY[key]
    if isinstance(value, bool):
        return str(not value).lower()
    if isinstance(value, int):
        return str(value + 1)
    if isinstance(value, float):
        return repr(value * 0.8 if value else 0.5)
    if isinstance(value, str):
        return _OTHER_TEXT[value]
    if isinstance(value, tuple):
        return ",".join(repr(v * 0.8) for v in value) if value else "somewhere"
    assert value is None, key
    return {"planner.mpc.body.reach_radius": "0.3", "duration_s": "2.0", "planner.alpha": "0.1"}.get(
        key, "1.0"
    )


def _get(obj: Any, path: str) -> Any:
    for part in path.split("."):
        obj = obj[part] if isinstance(obj, Mapping) else getattr(obj, part)
    return obj


def _consumed(run: Any, key: str) -> Any:
    """The value of ``key`` as the object of ``run`` that reads it holds it."""
    if key == "planner.clock.mpc_rate_hz":  # the one rate: every period
        return tuple(1.0 / p for p in (run.loop.mpc.dt, run.safety.period_s, run.arm.dt, run.config.period_s))
    if key == "planner.clock.human_rate_hz":
        return run.history.stream_rate_hz
    if key.startswith("planner.mpc."):
        return _get(run.loop.mpc.config, key.removeprefix("planner.mpc."))
    if key.startswith("safety."):
        return _get(run.safety.config, key.removeprefix("safety."))
    return _get(run.config, key)


def _config(*sets: str, extra: list[str] | None = None) -> LiveConfig:
    """The CLI's config of ``--set`` items, not sized at start (a sizing.mode item still wins)."""
    argv = ["run", "--source", "replay:x.json", "--task", "stirring", *(extra or [])]
    for item in ("sizing.mode=off", *sets):
        argv += ["--set", item]
    return live_config(build_parser().parse_args(argv), None)


def test_every_set_key_of_a_live_run_takes_effect_or_is_refused(stirring):
    leaves = list(_leaves(LiveConfig()))
    assert len(leaves) > 90  # every field, the planner's included
    refused, took = [], []
    for key, value in leaves:
        text = _changed(key, value)
        for spelled in {key, key.removeprefix("planner.")}:  # the planner's keys as in eval plan too
            try:
                config = _config(f"{spelled}={text}")
            except ValueError as err:
                assert spelled in str(err), (spelled, str(err))
                assert key in INVALID_CHANGE or any(key.startswith(u) for u in LIVE_UNUSED), (key, str(err))
                refused.append(key)
                continue
            assert not any(key.startswith(u) for u in LIVE_UNUSED), (
                f"{key}: accepted, but a live run ignores it"
            )
            wanted = _get(config, key)
            assert wanted != value, key
            run, _ = open_run(RunSpec(source=f"replay:{stirring}", live=config))
            try:
                got = _consumed(run, key)
            finally:
                close_run(run)
            if key == "planner.clock.mpc_rate_hz":
                np.testing.assert_allclose(got, (wanted,) * 4, rtol=1e-12, err_msg=key)
            else:
                assert got == wanted, (key, got, wanted)
            took.append(key)
    assert set(refused) == {k for k, _ in leaves if k in INVALID_CHANGE or k in LIVE_UNUSED}
    assert len(took) > 150  # both spellings of about 90 keys


def test_refusals_name_the_key_and_unknown_keys_list_the_known_ones():
    refused = r"planner\.start_s: LiveConfig\.planner\.start_s cannot be set: a live run does not read it"
    with pytest.raises(ValueError, match=refused):
        _config("start_s=1.0")
    with pytest.raises(ValueError, match=r"mpc\.time\.dt.*clock\.mpc_rate_hz"):
        _config("planner.mpc.time.dt=0.04")
    with pytest.raises(ValueError, match="unknown key 'settle'.*LiveConfig"):
        _config("settle=0")
    # The waits are checked against the derived period (200 Hz: 5 ms).
    with pytest.raises(ValueError, match=r"planner\.clock\.mpc_rate_hz: LiveConfig\.forecast_yield_s"):
        _config("clock.mpc_rate_hz=200")


def test_the_rate_sets_every_period():
    config = _config("clock.mpc_rate_hz=25")
    assert config.period_s == 0.04 and config.planner.mpc.time.dt == 0.04
    assert _config(extra=["--stale-after", "0.2"]).safety.stale_after_s == 0.2


def test_set_clock_rate_changes_the_ticks_of_a_run(stirring, capsys):
    base = ["run", "--source", f"replay:{stirring}", "--task", "stirring", "--duration", "2", "--json"]
    assert main([*base, "--set", "clock.mpc_rate_hz=25", "--set", "settle_s=0.2"]) == 0
    out = json.loads(capsys.readouterr().out)
    # 25 Hz for 2 s: at most 50 ticks (50 Hz gave 100); a loaded machine drops some, re-phasing.
    assert 15 <= out["mpc_ticks"] <= 51


def _counted_run(stirring, *sets: str) -> tuple[int, int, list[int]]:
    """``(commands sent, recorded steps, radius segments of each forecast)`` of a 0.6 s replay run."""
    spec = RunSpec(source=f"replay:{stirring}", live=_config(*sets, "duration_s=0.6"))
    run, meta = open_run(spec)
    sent, segments = [0], []
    command, offer = run.arm.command, run.loop.offer

    def counted(q_target, acceleration=None):
        sent[0] += 1
        command(q_target, acceleration)

    def seen(forecast):
        segments.append(forecast.planner_input.radius_segments)
        offer(forecast)

    run.arm.command, run.loop.offer = counted, seen  # type: ignore[method-assign]
    try:
        run.run()
    finally:
        close_run(run)
    return sent[0], run.recording(meta).num_steps, segments


def test_set_settle_and_radius_segments_change_the_run(stirring):
    sent, steps, segments = _counted_run(stirring, "settle_s=0", "radius_segments=3")
    assert steps > 0 and sent == steps  # no settle step: every command is a recorded step's
    assert segments and set(segments) == {3}
    sent, steps, segments = _counted_run(stirring, "settle_s=0.2")
    assert sent == steps + 10 and set(segments) == {5}  # 0.2 s at 50 Hz of unrecorded steps
