"""The live view on loopback: its page over HTTP, and a scene update seen by a websocket client."""

from __future__ import annotations

import time
import urllib.request
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pytest

from manicast.robot.config import READY_POSE
from manicast.runtime.interfaces import OBSERVATION_JOINTS, HumanObservation

viser = pytest.importorskip("viser", reason="the live view needs the viser package (extra 'view')")
ws_client = pytest.importorskip("websockets.sync.client")
msgpack = pytest.importorskip("msgspec.msgpack")
zstandard = pytest.importorskip("zstandard")

from manicast.runtime.view import LiveView, ViewConfig, ViewSnapshot, as_view_snapshot  # noqa: E402


def _decode(frame: bytes) -> list[dict]:
    """The messages of one viser websocket frame (zstd-compressed msgpack, then raw buffers)."""
    inner = int.from_bytes(frame[:8], "little")
    size = int.from_bytes(frame[8:16], "little")
    payload = zstandard.ZstdDecompressor().decompress(frame[16 : 16 + size], max_output_size=inner)
    return msgpack.decode(payload)["messages"]


def _strings(value) -> list[str]:
    if isinstance(value, str):
        return [value]
    if isinstance(value, dict):
        return [s for v in value.values() for s in _strings(v)]
    if isinstance(value, (list, tuple)):
        return [s for v in value for s in _strings(v)]
    return []


def _texts(connection, until: str | None, timeout_s: float) -> list[str]:
    """Every string in the messages received until one contains ``until`` (or ``timeout_s`` passes)."""
    texts: list[str] = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            frame = connection.recv(timeout=max(0.01, deadline - time.monotonic()))
        except TimeoutError:
            break
        for m in _decode(frame):
            texts.extend(_strings(m))
        if until is not None and any(until in t for t in texts):
            break
    return texts


def snapshot(t: float, safety: str) -> ViewSnapshot:
    rng = np.random.default_rng(0)
    human = rng.normal([0.0, 0.0, 1.2], 0.2, size=(len(OBSERVATION_JOINTS), 3))
    missing = np.zeros(len(OBSERVATION_JOINTS), bool)
    missing[3] = True
    forecast = human[None, :7] + np.linspace(0, 0.3, 25)[:, None, None]
    return ViewSnapshot(
        t, human, missing, forecast, np.asarray(READY_POSE), "stir", safety, "stale at 1.20 s"
    )


def test_page_and_scene_update_on_loopback():
    with LiveView(ViewConfig(port=0)) as view:
        assert view.port > 0 and view.url == f"http://127.0.0.1:{view.port}/"
        with urllib.request.urlopen(view.url, timeout=30) as page:
            assert page.status == 200
            assert "<html" in page.read().decode("utf-8", "replace").lower()
        url = f"ws://127.0.0.1:{view.port}"
        with ws_client.connect(url, subprotocols=[f"viser-v{viser.__version__}"], open_timeout=30) as conn:
            before = _texts(conn, None, timeout_s=1.0)  # the scene as it was: no status yet
            assert not any("safety" in t for t in before)
            assert view.update(snapshot(1.25, "braking"), now_s=10.0)
            texts = _texts(conn, "braking", timeout_s=30.0)
            assert any("mode: stir | safety: braking" in t and "stale at 1.20 s" in t for t in texts), texts
            assert "LabelMessage" in texts and "BatchedMeshesMessage" in texts  # the status, the spheres
            assert not view.update(snapshot(1.26, "holding"), now_s=10.01)  # faster than 30 Hz: skipped
            assert view.update(snapshot(1.30, "holding"), now_s=10.05)  # an update of the same nodes
            texts = _texts(conn, "safety: holding", timeout_s=30.0)
            assert any("t = 1.30 s | mode: stir | safety: holding" in t for t in texts), texts
        assert (view.drawn, view.skipped) == (2, 1)


def test_update_survives_partial_or_bad_snapshots(capsys):
    with LiveView(ViewConfig(port=0, max_rate_hz=1e6)) as view:
        assert view.update(ViewSnapshot(0.0))  # nothing known yet
        assert view.update(ViewSnapshot(0.1, q=np.full(7, np.nan), forecast=np.zeros((25, 3, 3))))
        assert view.update(ViewSnapshot(0.2, human=np.full((8, 3), np.nan)))
    assert not view.update(ViewSnapshot(0.3))  # closed: nothing to draw on
    assert capsys.readouterr().out == ""  # a library prints nothing (viser's banner goes to the log)


@dataclass(frozen=True)
class LoopSnapshot:
    """The fields of the live loop's snapshot that the view reads (``manicast.runtime.live``)."""

    step: SimpleNamespace
    observation: HumanObservation | None
    forecast: np.ndarray | None
    safety: str


def test_the_live_loops_snapshot_is_drawn_too():
    human = snapshot(0.0, "").human
    state = np.stack([np.asarray(READY_POSE), np.zeros(7), np.zeros(7)])
    step = SimpleNamespace(time_s=2.5, state=state, status=SimpleNamespace(mode="retract"))
    obs = HumanObservation(2.49, 299, human.astype(np.float32), np.zeros(8, bool))
    loop_snapshot = LoopSnapshot(step, obs, np.zeros((25, 7, 3), np.float32), "running")
    view_snapshot = as_view_snapshot(loop_snapshot)
    assert (view_snapshot.time_s, view_snapshot.task_mode, view_snapshot.safety) == (
        2.5,
        "retract",
        "running",
    )
    np.testing.assert_array_equal(view_snapshot.q, READY_POSE)
    assert view_snapshot.human is obs.joints and as_view_snapshot(view_snapshot) is view_snapshot
    with LiveView(ViewConfig(port=0)) as view:
        assert view.update(loop_snapshot, now_s=1.0)
        assert view.update(LoopSnapshot(step, None, None, "holding"), now_s=2.0)  # before any frame


def test_view_config_errors():
    with pytest.raises(ValueError, match="port"):
        ViewConfig(port=70000)
    with pytest.raises(ValueError, match="max_rate_hz"):
        ViewConfig(max_rate_hz=0.0)
    with pytest.raises(RuntimeError, match="not started"):
        _ = LiveView().port
