"""A whole live run (NatNet source, forecaster, MPC, watchdog, sim arm) under a rain of bad packets.

The source's own tests (test_runtime_natnet_source.py) show each kind of bad packet dropped and
counted; this one shows that, mixed into a real stream while the loop runs, none of them stops or
breaks the loop: the run ends at its duration with no part failed, and every command the arm got
was finite and within the joint limits. Wall clock (a threaded live run, as in
test_runtime_live.py); what it asserts holds whatever the timing.
"""

from __future__ import annotations

import socket
import threading
from dataclasses import replace

import numpy as np
import pytest

from manicast.config_overrides import apply_values
from manicast.data.comad import write_comad_episode
from manicast.data.synth.generate import generate_episode, participants
from manicast.robot.config import FrankaConfig
from manicast.runtime.live import LiveConfig
from manicast.sim.rollout import ClosedLoopConfig

pytest.importorskip("natnet", reason="the NatNet source needs the natnet package (extra 'live')")

from manicast.runtime.natnet_server import NatNetServer, StreamConfig  # noqa: E402
from manicast.runtime.session import RunSpec, close_run, open_run  # noqa: E402

PLANNER = apply_values(ClosedLoopConfig(threads=1), {"mpc.mppi.num_particles": 48, "mpc.mppi.horizon": 10})


@pytest.fixture(scope="module")
def stirring(tmp_path_factory):
    episode = generate_episode("reactive_stirring", 0, participants(0), 0, quick=True).episode
    return episode, write_comad_episode(episode, tmp_path_factory.mktemp("natnet") / "stirring_0.json")


def _rain(server: NatNetServer, stop: threading.Event, seed: int = 0) -> dict[str, int]:
    """Send bad packets to the server's client until ``stop``: garbage, truncated, corrupt, old, far ahead."""
    rng = np.random.default_rng(seed)
    sent = dict.fromkeys(("garbage", "truncated", "corrupt", "old", "duplicate", "ahead"), 0)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        while not stop.wait(0.004):
            clients = server.clients()
            if not clients:
                continue
            k = server._frame  # the newest frame the server sent
            good = server.frame_packet(k)
            kind = list(sent)[int(rng.integers(len(sent)))]
            if kind == "garbage":
                packet = rng.bytes(int(rng.integers(0, 800)))
            elif kind == "truncated":
                packet = good[: int(rng.integers(1, len(good)))]
            elif kind == "corrupt":
                flipped = bytearray(good)
                flipped[int(rng.integers(4, len(good)))] ^= 0xFF
                packet = bytes(flipped)
            elif kind == "old":
                packet = server.frame_packet(max(0, k - int(rng.integers(1, 60))))
            elif kind == "duplicate":
                packet = good
            else:  # a corrupt timestamp an hour ahead: must not block every later frame
                packet = server.frame_packet(k + 120 * 3600)
            for addr in clients:
                sock.sendto(packet, addr)
            sent[kind] += 1
    return sent


def test_bad_packets_never_stop_or_break_the_live_loop(stirring):
    episode, path = stirring
    duration = 3.0
    with NatNetServer(episode, StreamConfig(command_port=0)) as server:
        spec = RunSpec(
            source=f"natnet:127.0.0.1:{server.port}",
            task="stirring",
            episode=str(path),
            live=LiveConfig(replace(PLANNER, settle_s=0.2), duration_s=duration),
        )
        live, _ = open_run(spec)
        commands: list[np.ndarray] = []
        command = live.arm.command

        def recorded(q_target, acceleration=None):  # the real arm, every target kept
            commands.append(np.array(q_target, dtype=np.float64))
            command(q_target, acceleration)

        live.arm.command = recorded  # type: ignore[method-assign]
        stop, sent = threading.Event(), {}
        rain = threading.Thread(target=lambda: sent.update(_rain(server, stop)), daemon=True)
        rain.start()
        try:
            live.run()
        finally:
            stop.set()
            rain.join(5.0)
            source = live.source
            close_run(live)
    assert live.errors == []
    assert live.stats.mpc_ticks >= 0.5 * duration * 50  # it ran to its duration (the stream did not end)
    assert sum(sent.values()) > 100 and min(sent.values()) > 0, sent
    assert source.dropped_undecodable > 0 and source.dropped_out_of_order > 0
    assert source.dropped_early > 0  # the hour-ahead stamps
    q = np.array(commands)
    lim = FrankaConfig().limits
    assert len(q) > 0 and np.isfinite(q).all()
    assert (q >= np.asarray(lim.q_min)).all() and (q <= np.asarray(lim.q_max)).all()
    rec = live.recording({})
    assert np.isfinite(rec.q).all()
