"""The live 3-D view in a browser: the person, the forecast, the arm and its spheres, mode and safety.

It is a `viser <https://viser.studio>`_ server (``pip install 'manicast[view]'``): headless (it
needs no display, only a port), opened in any browser at :attr:`LiveView.url`. The control loop
calls :meth:`LiveView.update` with a :class:`ViewSnapshot` (or its own snapshot of an MPC step,
see :func:`as_view_snapshot`) whenever it likes; updates faster than
:attr:`ViewConfig.max_rate_hz` are skipped, so a 120 Hz loop costs the view at most 30 redraws a
second. The scene is in the world frame of the forecasts (metres, z up):

* ``/human``: the observed joints (points) and the bones between them (lines);
* ``/forecast``: the forecast joints of every future frame (points, fading) and the wrists' paths;
* ``/arm``: the links of the arm at ``q`` (lines) and its collision spheres
  (:data:`~manicast.robot.spheres.FRANKA_SPHERES`), coloured by the safety state;
* ``/status``: a label with the time, the task mode and the safety state, also shown in the panel.
"""

from __future__ import annotations

import contextlib
import io
import logging
import math
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np
import torch

from manicast.robot.config import NUM_JOINTS, FrankaConfig
from manicast.robot.kinematics import FrankaKinematics
from manicast.robot.spheres import FRANKA_SPHERES
from manicast.runtime.interfaces import OBSERVATION_JOINTS
from manicast.skeleton import FORECAST_BONES, FORECAST_JOINTS, WRIST_INDICES

logger = logging.getLogger(__name__)

#: Colours (RGB 0-255) of the arm's spheres per safety state; any other state is grey.
SAFETY_COLOURS: dict[str, tuple[int, int, int]] = {
    "running": (60, 180, 75),
    "braking": (245, 130, 48),
    "holding": (230, 25, 75),
}
_HUMAN_COLOUR = (0, 130, 200)
_FORECAST_COLOUR = (145, 30, 180)
_ARM_COLOUR = (80, 80, 80)
#: Bones drawn for an observation: the forecast bones plus back top -> waist.
_OBSERVATION_BONES: tuple[tuple[int, int], ...] = (*FORECAST_BONES, (0, len(FORECAST_JOINTS)))


@dataclass(frozen=True)
class ViewConfig:
    """Where the view serves and how often it redraws.

    Attributes:
        host: address the web server binds to (``127.0.0.1``: this machine only; ``0.0.0.0``: all).
        port: TCP port (8080); 0 picks a free one (see :attr:`LiveView.port`).
        max_rate_hz: most redraws per second; faster updates are skipped.
        robot: the arm's placement and limits (where the arm is drawn).
    """

    host: str = "127.0.0.1"
    port: int = 8080
    max_rate_hz: float = 30.0
    robot: FrankaConfig = field(default_factory=FrankaConfig)

    def __post_init__(self) -> None:
        if not 0 <= self.port < 65536:
            raise ValueError(f"ViewConfig.port must be a TCP port 0..65535 (got {self.port!r})")
        if not (math.isfinite(self.max_rate_hz) and self.max_rate_hz > 0):
            raise ValueError(f"ViewConfig.max_rate_hz must be > 0 Hz (got {self.max_rate_hz!r})")


@dataclass(frozen=True)
class ViewSnapshot:
    """What the loop knows at one moment (any field may be None when not known yet).

    Attributes:
        time_s: the loop's time, seconds.
        human: ``(J + 1, 3)`` observed joints of :data:`OBSERVATION_JOINTS`, world metres.
        human_missing: ``(J + 1,)`` bool, True where a joint was not observed (not drawn).
        forecast: ``(T_fut, J, 3)`` forecast of :data:`~manicast.skeleton.FORECAST_JOINTS`, world metres.
        q: ``(D,)`` the arm's joint positions, rad.
        task_mode: the task's mode (e.g. ``"stir"``, ``"retract"``).
        safety: the safety state (``"running"``, ``"braking"``, ``"holding"``).
        detail: a line of text shown under the state (e.g. the last safety event).
    """

    time_s: float
    human: np.ndarray | None = None
    human_missing: np.ndarray | None = None
    forecast: np.ndarray | None = None
    q: np.ndarray | None = None
    task_mode: str = ""
    safety: str = ""
    detail: str = ""


def as_view_snapshot(snapshot: Any) -> ViewSnapshot:
    """A :class:`ViewSnapshot` from itself or from the live loop's snapshot.

    The live loop's snapshot (``manicast.runtime.live.Snapshot``) carries ``step`` (the loop's
    step: ``time_s``, ``state`` ``(3, D)``, ``status.mode``), ``observation`` (a
    :class:`~manicast.runtime.interfaces.HumanObservation` or None), ``forecast`` ``(T_fut, J, 3)``
    or None and ``safety`` (the state's name).
    """
    if isinstance(snapshot, ViewSnapshot):
        return snapshot
    step, obs = snapshot.step, snapshot.observation
    return ViewSnapshot(
        time_s=float(step.time_s),
        human=None if obs is None else obs.joints,
        human_missing=None if obs is None else obs.missing,
        forecast=snapshot.forecast,
        q=np.asarray(step.state)[0],
        task_mode=str(step.status.mode),
        safety=str(snapshot.safety),
    )


def _import_viser() -> Any:
    try:
        import viser
    except ImportError as err:  # pragma: no cover - depends on the environment
        raise ImportError("the live view needs the viser package: pip install 'manicast[view]'") from err
    return viser


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """Send what viser prints on start and stop (a banner, "Server stopped") to the log instead.

    It swaps the process's ``sys.stdout`` for the duration (viser prints from its server thread,
    which ``stop`` joins), so call it only around starting and stopping.
    """
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        yield
    if text.getvalue().strip():
        logger.debug("viser: %s", text.getvalue().strip())


def _unit_icosphere() -> tuple[np.ndarray, np.ndarray]:
    """Vertices ``(12, 3)`` and faces ``(20, 3)`` of a unit icosahedron (a sphere at this size)."""
    p = (1 + math.sqrt(5)) / 2
    v = np.array(
        [[-1, p, 0], [1, p, 0], [-1, -p, 0], [1, -p, 0], [0, -1, p], [0, 1, p]]
        + [[0, -1, -p], [0, 1, -p], [p, 0, -1], [p, 0, 1], [-p, 0, -1], [-p, 0, 1]],
        dtype=np.float32,
    )
    f = np.array(
        [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4]]
        + [[11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8]]
        + [[3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]],
        dtype=np.uint32,
    )
    return v / np.linalg.norm(v, axis=1, keepdims=True), f


def _segments(points: np.ndarray, bones: tuple[tuple[int, int], ...], drawn: np.ndarray) -> np.ndarray:
    """``(N, 2, 3)`` line segments of the bones whose both ends are drawn."""
    pairs = [(i, j) for i, j in bones if drawn[i] and drawn[j]]
    if not pairs:
        return np.zeros((0, 2, 3), np.float32)
    return np.stack([np.stack([points[i], points[j]]) for i, j in pairs]).astype(np.float32)


class LiveView:
    """The browser view of a live run (see the module docstring); a context manager.

    Args:
        config: host, port, redraw rate, the arm's placement.

    Attributes:
        drawn: snapshots drawn so far; skipped: snapshots skipped by the rate limit.
    """

    def __init__(self, config: ViewConfig | None = None) -> None:
        self.config = config or ViewConfig()
        self._viser = _import_viser()
        self._server: Any = None
        self._kinematics = FrankaKinematics(self.config.robot, spheres=FRANKA_SPHERES, dtype=torch.float64)
        self._radii = self._kinematics.sphere_radii.numpy().astype(np.float32)
        self._sphere_mesh = _unit_icosphere()
        self._lock = threading.Lock()
        self._last_draw = -math.inf
        self._status: Any = None
        self._handles: dict[str, Any] = {}
        self.drawn = 0
        self.skipped = 0

    def start(self) -> LiveView:
        """Start serving (returns self); the page is at :attr:`url`."""
        if self._server is None:
            with _quiet():
                server = self._viser.ViserServer(host=self.config.host, port=self.config.port, verbose=False)
            server.scene.set_up_direction("+z")
            server.scene.add_grid("/ground", width=4.0, height=4.0, position=(0.0, 0.0, 0.0))
            self._status = server.gui.add_markdown("**waiting for the loop**")
            self._server = server
            logger.info("live view at %s", self.url)
        return self

    @property
    def port(self) -> int:
        """The TCP port served (the one bound when the config asked for 0)."""
        if self._server is None:
            raise RuntimeError("LiveView.port: the view is not started (call start())")
        return int(self._server.get_port())

    @property
    def url(self) -> str:
        """``http://host:port/`` of the page."""
        host = "127.0.0.1" if self.config.host in ("0.0.0.0", "") else self.config.host
        return f"http://{host}:{self.port}/"

    def close(self) -> None:
        """Stop serving (idempotent)."""
        if self._server is not None:
            with _quiet():
                self._server.stop()
            self._server = None
            self._handles.clear()

    def __enter__(self) -> LiveView:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def update(self, snapshot: Any, now_s: float | None = None) -> bool:
        """Redraw the scene; False when skipped by the rate limit (or not started).

        Args:
            snapshot: a :class:`ViewSnapshot`, or the live loop's snapshot (see :func:`as_view_snapshot`).
            now_s: the wall time for the rate limit, seconds (default ``time.monotonic()``).
        """
        now = time.monotonic() if now_s is None else float(now_s)
        with self._lock:
            if self._server is None or now - self._last_draw < 1.0 / self.config.max_rate_hz:
                self.skipped += 1
                return False
            self._last_draw = now
            snapshot = as_view_snapshot(snapshot)
            scene = self._server.scene
            with self._server.atomic():
                self._draw_human(scene, snapshot)
                self._draw_forecast(scene, snapshot)
                self._draw_arm(scene, snapshot)
                self._draw_status(scene, snapshot)
            self._server.flush()
            self.drawn += 1
            return True

    def _put(self, name: str, make: Callable[[], Any], **props: Any) -> None:
        """Create node ``name`` with ``make()`` once; later only set ``props`` (cheaper) and show it."""
        handle = self._handles.get(name)
        if handle is None:
            self._handles[name] = make()
            return
        for key, value in props.items():
            setattr(handle, key, value)
        handle.visible = True

    def _hide(self, *names: str) -> None:
        for name in names:
            if name in self._handles:
                self._handles[name].visible = False

    def _draw_human(self, scene: Any, s: ViewSnapshot) -> None:
        if s.human is None:
            return
        joints = np.asarray(s.human, dtype=np.float32).reshape(len(OBSERVATION_JOINTS), 3)
        drawn = np.asarray(np.isfinite(joints).all(axis=1))
        if s.human_missing is not None:
            drawn &= ~np.asarray(s.human_missing, dtype=bool)
        points = np.ascontiguousarray(joints[drawn])
        if len(points):
            make = partial(
                scene.add_point_cloud,
                "/human/joints",
                points,
                _HUMAN_COLOUR,
                point_size=0.04,
                precision="float32",
            )
            self._put("/human/joints", make, points=points)
        else:
            self._hide("/human/joints")
        bones = _segments(joints, _OBSERVATION_BONES, drawn)
        if len(bones):
            make = partial(scene.add_line_segments, "/human/bones", bones, _HUMAN_COLOUR, thickness=0.015)
            self._put("/human/bones", make, points=bones)
        else:
            self._hide("/human/bones")

    def _draw_forecast(self, scene: Any, s: ViewSnapshot) -> None:
        if s.forecast is None:
            return
        f = np.asarray(s.forecast, dtype=np.float32)
        if f.ndim != 3 or f.shape[1:] != (len(FORECAST_JOINTS), 3) or not np.isfinite(f).all():
            logger.debug("live view: skipped a forecast of shape %s (not finite or not (T, J, 3))", f.shape)
            self._hide("/forecast/joints", "/forecast/wrists")
            return
        fade = np.linspace(1.0, 0.35, f.shape[0], dtype=np.float32)[:, None, None]
        shade = np.broadcast_to(np.asarray(_FORECAST_COLOUR, np.float32), f.shape) * fade
        colours = shade.reshape(-1, 3).astype(np.uint8)
        points = np.ascontiguousarray(f.reshape(-1, 3))
        make = partial(
            scene.add_point_cloud, "/forecast/joints", points, colours, point_size=0.02, precision="float32"
        )
        self._put("/forecast/joints", make, points=points, colors=colours)
        paths = np.concatenate([np.stack([f[:-1, w], f[1:, w]], axis=1) for w in WRIST_INDICES])
        make = partial(scene.add_line_segments, "/forecast/wrists", paths, _FORECAST_COLOUR, thickness=0.008)
        self._put("/forecast/wrists", make, points=paths)

    def _draw_arm(self, scene: Any, s: ViewSnapshot) -> None:
        if s.q is None:
            return
        q = np.asarray(s.q, dtype=np.float64)
        if q.shape != (NUM_JOINTS,) or not np.isfinite(q).all():
            logger.debug("live view: skipped an arm state %s (not (7,) finite rad)", q.tolist())
            return
        fk = self._kinematics.forward(torch.from_numpy(q).reshape(1, -1), with_links=True)
        assert fk.link_pos is not None
        links = fk.link_pos[0].numpy().astype(np.float32)
        segments = np.stack([links[:-1], links[1:]], axis=1)
        make = partial(scene.add_line_segments, "/arm/links", segments, _ARM_COLOUR, thickness=0.03)
        self._put("/arm/links", make, points=segments)
        centres = fk.spheres[0].numpy().astype(np.float32)
        colour = np.asarray(SAFETY_COLOURS.get(s.safety, (150, 150, 150)), np.uint8)
        vertices, faces = self._sphere_mesh
        make = partial(
            scene.add_batched_meshes_simple,
            "/arm/spheres",
            vertices,
            faces,
            batched_wxyzs=np.tile(np.array([1.0, 0.0, 0.0, 0.0], np.float32), (len(centres), 1)),
            batched_positions=centres,
            batched_scales=self._radii,
            batched_colors=colour,
            opacity=0.5,
        )
        self._put("/arm/spheres", make, batched_positions=centres, batched_colors=colour)

    def _draw_status(self, scene: Any, s: ViewSnapshot) -> None:
        text = f"t = {s.time_s:.2f} s | mode: {s.task_mode or '-'} | safety: {s.safety or '-'}"
        if s.detail:
            text += f"\n{s.detail}"
        make = partial(scene.add_label, "/status", text, position=(0.0, 0.0, 2.2))
        self._put("/status", make, text=text)
        if self._status is not None:
            self._status.content = text.replace("\n", "  \n")
