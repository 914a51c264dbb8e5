"""Batched forward kinematics, sphere centres and Jacobians of the Franka Research 3.

The MPC evaluates ``K x H`` (500 x 30 = 15,000) configurations per control step, so forward
kinematics must cost about a millisecond. The fast path never builds 4x4 matrices: every modified
DH step ``RotX(alpha) TransX(a) RotZ(theta) TransZ(d)`` with ``alpha`` in ``{0, +-pi/2}`` is a
signed swap of two frame axes followed by a planar rotation of the x/y axes, i.e. a handful of
element-wise multiply-adds over the batch. Link poses, sphere centres and the geometric Jacobian
all come out of that one sweep.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from manicast.robot import _tcp_kernel
from manicast.robot.config import (
    DH_A,
    DH_ALPHA,
    DH_D,
    HAND_YAW,
    LINK_NAMES,
    NUM_JOINTS,
    TCP_OFFSET,
    FrankaConfig,
)
from manicast.robot.spheres import FRANKA_SPHERES, SphereModel


@dataclass(frozen=True)
class JointLimitTensors:
    """Joint limits as tensors ``(D,)`` on the kinematics' device (radians, seconds)."""

    q_min: torch.Tensor
    q_max: torch.Tensor
    v_max: torch.Tensor
    a_max: torch.Tensor
    j_max: torch.Tensor


@dataclass(frozen=True)
class FKResult:
    """Forward kinematics of a batch of ``N`` configurations, world frame, metres.

    Attributes:
        ee_pos: tool centre point position ``(N, 3)``.
        ee_rot: tool centre point orientation ``(N, 3, 3)`` (columns: the TCP axes in world).
        spheres: collision sphere centres ``(N, S, 3)`` of the kinematics' sphere model.
        link_pos: origins of the frames of :data:`~manicast.robot.config.LINK_NAMES`
            ``(N, L, 3)``, or ``None`` unless asked for.
        link_rot: orientations of those frames ``(N, L, 3, 3)``, or ``None`` unless asked for.
        jacobian: geometric TCP Jacobian ``(N, 6, D)`` (see :meth:`FrankaKinematics.jacobian`),
            or ``None`` unless asked for.
        manipulability: ``sqrt(det(J J^T))`` ``(N,)``, or ``None`` unless asked for.
        other_spheres: centres ``(N, S', 3)`` of further sphere models asked for, by model name.
    """

    ee_pos: torch.Tensor
    ee_rot: torch.Tensor
    spheres: torch.Tensor
    link_pos: torch.Tensor | None = None
    link_rot: torch.Tensor | None = None
    jacobian: torch.Tensor | None = None
    manipulability: torch.Tensor | None = None
    other_spheres: dict[str, torch.Tensor] = field(default_factory=dict)


class FrankaKinematics:
    """Batched kinematics of a Franka Research 3 placed by a :class:`FrankaConfig`.

    Args:
        config: base placement, poses and limits.
        spheres: the collision sphere model whose centres :meth:`forward` returns.
        device: torch device of every tensor produced (CPU by default; CUDA works the same).
        dtype: floating dtype (``torch.float32`` for the MPC, ``torch.float64`` for checks).
    """

    def __init__(
        self,
        config: FrankaConfig | None = None,
        spheres: SphereModel = FRANKA_SPHERES,
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
    ):
        self.config = config if config is not None else FrankaConfig()
        self.sphere_model = spheres
        self.device = torch.device(device)
        self.dtype = dtype
        kw: dict[str, Any] = {"device": self.device, "dtype": dtype}
        lim = self.config.limits
        self.limits = JointLimitTensors(
            q_min=torch.tensor(lim.q_min, **kw),
            q_max=torch.tensor(lim.q_max, **kw),
            v_max=torch.tensor(lim.v_max, **kw),
            a_max=torch.tensor(lim.a_max, **kw),
            j_max=torch.tensor(lim.j_max, **kw),
        )
        self.base_position = torch.tensor(self.config.base_position, **kw)
        self.base_rotation = torch.tensor(self.config.base_rotation, **kw).reshape(3, 3)
        self.rest_pose = torch.tensor(self.config.rest_pose, **kw)
        self.stir_pose = torch.tensor(self.config.stir_pose, **kw)
        self.sphere_radii = torch.tensor(spheres.radii, **kw)
        self._layouts: dict[SphereModel, tuple[torch.Tensor, tuple[tuple[int, int, int], ...]]] = {}
        self._host_chains: dict[str, tuple[np.ndarray, ...]] = {}

    @property
    def num_spheres(self) -> int:
        """Number of collision spheres ``S``."""
        return self.sphere_model.num_spheres

    def _check_q(self, q: torch.Tensor, finite: bool = True) -> torch.Tensor:
        if not isinstance(q, torch.Tensor) or q.ndim < 1 or q.shape[-1] != NUM_JOINTS:
            shape = tuple(q.shape) if isinstance(q, torch.Tensor) else type(q).__name__
            raise ValueError(
                f"FrankaKinematics: q: expected a tensor of shape (..., {NUM_JOINTS}) (got {shape})"
            )
        q = q.to(device=self.device, dtype=self.dtype)
        if finite and not bool(torch.isfinite(q).all()):
            bad = torch.nonzero(~torch.isfinite(q))[0].tolist()
            raise ValueError(
                f"FrankaKinematics: q: non-finite joint angle at index {bad} (got {q[tuple(bad)].item()!r})"
            )
        return q

    def _frames(self, q: torch.Tensor) -> list[tuple[torch.Tensor, ...]]:
        """World frames ``(x, y, z, p)`` of every entry of ``LINK_NAMES``, each ``(3, N)``.

        Batch-last layout: each axis component is a contiguous row over the batch, so every
        update below is an element-wise multiply-add over ``N`` numbers.
        """
        n = q.shape[0]
        qt = q.t().contiguous()  # (D, N): each joint a contiguous row
        cq, sq = torch.cos(qt), torch.sin(qt)  # (D, N)
        rb = self.base_rotation
        x = rb[:, 0:1].expand(3, n)
        y = rb[:, 1:2].expand(3, n)
        z = rb[:, 2:3].expand(3, n)
        p = self.base_position.unsqueeze(1).expand(3, n)
        frames: list[tuple[torch.Tensor, ...]] = [(x, y, z, p)]
        for i in range(NUM_JOINTS + 1):  # seven joints, then the fixed flange
            alpha, a, d = DH_ALPHA[i], DH_A[i], DH_D[i]
            if a != 0.0:
                p = torch.add(p, x, alpha=a)
            # RotX(alpha): a signed swap of y and z for alpha = +-pi/2.
            if alpha > 0.5:
                y, z = z, -y
            elif alpha < -0.5:
                y, z = -z, y
            if i < NUM_JOINTS:
                c, s = cq[i], sq[i]
                x, y = torch.addcmul(c * x, s, y), torch.addcmul(c * y, s, x, value=-1.0)
            if d != 0.0:
                p = torch.add(p, z, alpha=d)
            frames.append((x, y, z, p))
        # Hand: a fixed yaw of the flange; TCP: along the hand's z axis.
        ch, sh = math.cos(HAND_YAW), math.sin(HAND_YAW)
        xh = torch.add(x * ch, y, alpha=sh)
        yh = torch.add(y * ch, x, alpha=-sh)
        frames.append((xh, yh, z, p))
        frames.append((xh, yh, z, torch.add(p, z, alpha=TCP_OFFSET)))
        return frames

    def _sphere_layout(self, model: SphereModel) -> tuple[torch.Tensor, tuple[tuple[int, int, int], ...]]:
        """Homogeneous link-frame centres ``(S, 4)`` and runs ``(frame, start, stop)`` of a model."""
        if model not in self._layouts:
            kw: dict[str, Any] = {"device": self.device, "dtype": self.dtype}
            centres = torch.tensor(model.centres, **kw)
            homog = torch.cat((centres, torch.ones_like(centres[:, :1])), dim=1)
            runs: list[tuple[int, int, int]] = []
            for i, f in enumerate(model.frame_indices):
                if runs and runs[-1][0] == f:
                    runs[-1] = (f, runs[-1][1], i + 1)
                else:
                    runs.append((f, i, i + 1))
            self._layouts[model] = (homog, tuple(runs))
        return self._layouts[model]

    def _spheres(self, frames: list[tuple[torch.Tensor, ...]], n: int, model: SphereModel) -> torch.Tensor:
        """Sphere centres ``(S, 3, N)``: one small dense matmul per link, written in place."""
        homog, runs = self._sphere_layout(model)
        out = torch.empty(model.num_spheres, 3, n, device=self.device, dtype=self.dtype)
        stacked: dict[int, torch.Tensor] = {}
        for f, start, stop in runs:
            if f not in stacked:
                stacked[f] = torch.stack(frames[f]).reshape(4, 3 * n)  # rows: x, y, z, origin
            torch.mm(homog[start:stop], stacked[f], out=out[start:stop].view(-1, 3 * n))
        return out

    @staticmethod
    def _batch_order(q: torch.Tensor) -> tuple[torch.Tensor, tuple[int, ...], bool]:
        """Flatten ``q`` to ``(N, D)`` in storage order.

        A ``(K, H, D)`` batch (particles x steps) is stored step-major, ``(H, K)``, so that for each
        step the particles are contiguous: the layout the distance kernels vectorise over.
        """
        lead = tuple(q.shape[:-1])
        swap = q.ndim == 3
        flat = (q.transpose(0, 1) if swap else q).reshape(-1, NUM_JOINTS)
        return flat, lead, swap

    @staticmethod
    def _restore(t: torch.Tensor, lead: tuple[int, ...], swap: bool) -> torch.Tensor:
        """View a batch-last tensor ``(*F, N)`` as ``(*lead, *F)`` (no copy)."""
        nf = t.ndim - 1
        if swap:
            t = t.reshape(*t.shape[:-1], lead[1], lead[0])
            order = [nf + 1, nf, *range(nf)]
        else:
            t = t.reshape(*t.shape[:-1], *lead)
            order = [*range(nf, nf + len(lead)), *range(nf)]
        return t.permute(*order)

    def forward(
        self,
        q: torch.Tensor,
        with_links: bool = False,
        with_jacobian: bool = False,
        with_manipulability: bool = False,
        other_spheres: tuple[SphereModel, ...] = (),
        validate: bool = True,
    ) -> FKResult:
        """Forward kinematics of a batch, in one sweep over the joints.

        Args:
            q: joint angles ``(N, D)``, ``(K, H, D)`` or ``(..., D)``, radians; the outputs keep the
                leading axes.
            with_links: also return every frame of ``LINK_NAMES`` (costs memory).
            with_jacobian: also return the TCP Jacobian (from the same frames).
            with_manipulability: also return ``sqrt(det(J J^T))``.
            other_spheres: further sphere models whose centres to return (e.g. the snug model
                for self-collision next to the coarse one for the human), from the same frames.
            validate: check that every angle is finite (a ``ValueError`` otherwise). On a GPU the
                check synchronises with the host; callers whose angles are finite by construction
                (the rollout's clamped integrals) skip it there.

        Returns:
            :class:`FKResult` with leading axes as ``q``'s. The tensors are views of batch-last
            storage (``spheres`` of ``(K, H, D)`` input is a permuted ``(S, 3, H, K)`` block, the
            layout the distance kernels read without a copy): index and reshape them freely, and
            call ``.contiguous()`` before code that needs it.
        """
        q = self._check_q(q, finite=validate)
        q2, lead, swap = self._batch_order(q)
        n = q2.shape[0]
        frames = self._frames(q2)
        xe, ye, ze, pe = frames[-1]
        link_pos = link_rot = jac = manip = None
        if with_links:
            link_pos = self._restore(torch.stack([f[3] for f in frames]), lead, swap)
            rot = torch.stack([torch.stack(f[:3]) for f in frames])  # (L, axis, comp, N)
            link_rot = self._restore(rot.permute(0, 2, 1, 3), lead, swap)
        if with_jacobian or with_manipulability:
            jac_soa = self._jacobian_from_frames(frames)
            if with_jacobian:
                jac = self._restore(jac_soa, lead, swap)
            if with_manipulability:
                manip = self._restore(_manipulability_soa(jac_soa).unsqueeze(0), lead, swap)
                manip = manip.squeeze(-1)
        others = {m.name: self._restore(self._spheres(frames, n, m), lead, swap) for m in other_spheres}
        return FKResult(
            ee_pos=self._restore(pe, lead, swap),
            ee_rot=self._restore(torch.stack((xe, ye, ze), dim=1), lead, swap),
            spheres=self._restore(self._spheres(frames, n, self.sphere_model), lead, swap),
            link_pos=link_pos,
            link_rot=link_rot,
            jacobian=jac,
            manipulability=manip,
            other_spheres=others,
        )

    __call__ = forward

    def tcp(self, q: torch.Tensor, validate: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
        """The tool centre point alone: ``(ee_pos (..., 3), ee_rot (..., 3, 3))`` of :meth:`forward`.

        The same operations as :meth:`forward`'s TCP, bit for bit, without its collision spheres:
        for one configuration (the measured state of a control step) the spheres were half the
        time (0.64 -> 0.29 ms on the 2-core development machine).
        """
        q = self._check_q(q, finite=validate)
        q2, lead, swap = self._batch_order(q)
        xe, ye, ze, pe = self._frames(q2)[-1]
        return self._restore(pe, lead, swap), self._restore(torch.stack((xe, ye, ze), dim=1), lead, swap)

    def tcp_host(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`tcp` of host joint angles, NumPy in and out, without tensor operations.

        For the few configurations of a control step (the measured state): computed in this
        kinematics' dtype in one compiled call where numba is installed and the kinematics live on
        the CPU (:mod:`manicast.robot._tcp_kernel`; it agrees with :meth:`tcp` to rounding),
        through :meth:`tcp` otherwise.

        Args:
            q: joint angles ``(..., D)``, radians.

        Returns:
            ``(ee_pos (..., 3), ee_rot (..., 3, 3))`` float64, metres; columns of ``ee_rot``: the
            TCP frame's axes in world.

        Raises:
            ValueError: ``q`` not shaped ``(..., D)`` or not finite (as :meth:`tcp`).
        """
        arr = np.asarray(q, dtype=np.float64)
        if not _tcp_kernel.AVAILABLE or self.device.type != "cpu" or arr.ndim < 1:
            pos, rot = self.tcp(torch.from_numpy(arr))
            return pos.cpu().numpy().astype(np.float64), rot.cpu().numpy().astype(np.float64)
        if arr.shape[-1] != NUM_JOINTS:
            raise ValueError(
                f"FrankaKinematics: q: expected an array of shape (..., {NUM_JOINTS}) (got {arr.shape})"
            )
        if not np.isfinite(arr).all():
            bad = np.argwhere(~np.isfinite(arr))[0].tolist()
            raise ValueError(
                f"FrankaKinematics: q: non-finite joint angle at index {bad} (got {arr[tuple(bad)]!r})"
            )
        chain = self.host_chain(np.float32 if self.dtype == torch.float32 else np.float64)
        flat = np.ascontiguousarray(arr.reshape(-1, NUM_JOINTS), dtype=chain[0].dtype)
        position = np.empty((flat.shape[0], 3), dtype=flat.dtype)
        rotation = np.empty((flat.shape[0], 3, 3), dtype=flat.dtype)
        _tcp_kernel.tcp_into(flat, chain, position, rotation)
        lead = arr.shape[:-1]
        return position.reshape(*lead, 3).astype(np.float64), rotation.reshape(*lead, 3, 3).astype(np.float64)

    def host_chain(self, dtype: type[np.floating]) -> tuple[np.ndarray, ...]:
        """The kinematic chain as the compiled kernels read it, NumPy arrays of ``dtype`` (made once).

        ``(base (12,): the base frame's x, y, z axes and origin in world; dh_a, dh_d (D + 1,);
        swap (D + 1, 4): RotX(alpha) as (y, z) -> (yy y + yz z, zy y + zz z); hand (3,): cos and
        sin of the hand's yaw, the TCP offset)``: read by :meth:`tcp_host` and by the fused
        rollout (:mod:`manicast.planner._fused_kernels`).
        """
        key = np.dtype(dtype).name
        if key not in self._host_chains:
            rb = self.base_rotation.detach().cpu().double().numpy()
            origin = self.base_position.detach().cpu().double().numpy()
            base = np.concatenate([rb[:, 0], rb[:, 1], rb[:, 2], origin])
            swap = [
                (0.0, 1.0, -1.0, 0.0)
                if alpha > 0.5
                else (0.0, -1.0, 1.0, 0.0)
                if alpha < -0.5
                else (1.0, 0.0, 0.0, 1.0)
                for alpha in DH_ALPHA
            ]
            hand = (math.cos(HAND_YAW), math.sin(HAND_YAW), TCP_OFFSET)
            self._host_chains[key] = tuple(
                np.ascontiguousarray(np.asarray(a, dtype=np.float64), dtype=dtype)
                for a in (base, DH_A, DH_D, swap, hand)
            )
        return self._host_chains[key]

    def link_poses(self, q: torch.Tensor) -> torch.Tensor:
        """Homogeneous world poses of every frame of ``LINK_NAMES``: ``(..., L, 4, 4)``."""
        fk = self.forward(q, with_links=True)
        assert fk.link_pos is not None and fk.link_rot is not None
        lead = fk.link_pos.shape[:-1]
        out = torch.zeros(*lead, 4, 4, device=self.device, dtype=self.dtype)
        out[..., :3, :3] = fk.link_rot
        out[..., :3, 3] = fk.link_pos
        out[..., 3, 3] = 1.0
        return out

    def _jacobian_from_frames(self, frames: list[tuple[torch.Tensor, ...]]) -> torch.Tensor:
        """Geometric TCP Jacobian in batch-last layout ``(6, D, N)``."""
        pe = frames[-1][3]
        out = torch.empty(6, NUM_JOINTS, pe.shape[1], device=self.device, dtype=self.dtype)
        for j in range(NUM_JOINTS):
            z, p = frames[j + 1][2], frames[j + 1][3]  # joint j+1 turns about z of frame j+1
            r = pe - p
            # linear part: z x r, written component by component
            torch.sub(z[1] * r[2], z[2] * r[1], out=out[0, j])
            torch.sub(z[2] * r[0], z[0] * r[2], out=out[1, j])
            torch.sub(z[0] * r[1], z[1] * r[0], out=out[2, j])
            out[3:, j] = z
        return out

    def jacobian(self, q: torch.Tensor) -> torch.Tensor:
        """Geometric Jacobian of the tool centre point in the world frame.

        Args:
            q: joint angles ``(..., D)``, radians.

        Returns:
            ``(..., 6, D)``: rows 0-2 linear velocity (m/s per rad/s), rows 3-5 angular velocity
            (rad/s per rad/s), both in world axes. A view of batch-last storage.
        """
        q = self._check_q(q)
        q2, lead, swap = self._batch_order(q)
        return self._restore(self._jacobian_from_frames(self._frames(q2)), lead, swap)

    def manipulability(self, q: torch.Tensor) -> torch.Tensor:
        """Yoshikawa manipulability ``sqrt(det(J J^T))`` of the TCP, STORM's measure.

        See :func:`manipulability_from_jacobian`.

        Args:
            q: joint angles ``(..., D)``, radians.

        Returns:
            ``(...,)``, in m^3 (the linear rows of ``J`` carry metres).
        """
        q = self._check_q(q)
        q2, lead, swap = self._batch_order(q)
        value = _manipulability_soa(self._jacobian_from_frames(self._frames(q2)))
        return self._restore(value.unsqueeze(0), lead, swap).squeeze(-1)

    def link_names(self) -> tuple[str, ...]:
        """Names of the frames in ``FKResult.link_pos`` order."""
        return LINK_NAMES


def _manipulability_soa(jac: torch.Tensor) -> torch.Tensor:
    """``sqrt(det(J J^T))`` of batch-last Jacobians ``(6, D, N)`` -> ``(N,)``."""
    n = jac.shape[-1]
    # lower triangle of J J^T, one row over the batch per entry
    gram = torch.empty(6, 6, n, device=jac.device, dtype=jac.dtype)
    for r in range(6):
        for c in range(r + 1):
            torch.sum(jac[r] * jac[c], dim=0, out=gram[r, c])
    tiny = torch.finfo(jac.dtype).tiny
    chol: list[list[torch.Tensor]] = [[gram[0, 0]] * 6 for _ in range(6)]
    value = torch.ones_like(gram[0, 0])
    singular = torch.zeros_like(value, dtype=torch.bool)
    for j in range(6):
        pivot = gram[j, j].clone()
        for m in range(j):
            pivot.addcmul_(chol[j][m], chol[j][m], value=-1.0)
        singular |= pivot <= 0
        diag = torch.sqrt(pivot.clamp(min=tiny))
        value = value * diag
        inv = 1.0 / diag
        for i in range(j + 1, 6):
            entry = gram[i, j].clone()
            for m in range(j):
                entry.addcmul_(chol[i][m], chol[j][m], value=-1.0)
            chol[i][j] = entry * inv
        chol[j][j] = diag
    return torch.where(singular, torch.zeros_like(value), value)


def manipulability_from_jacobian(jacobian: torch.Tensor) -> torch.Tensor:
    """Yoshikawa manipulability ``sqrt(det(J J^T))`` of Jacobians ``(..., 6, D)`` -> ``(...)``.

    ``J J^T`` is 6x6 symmetric positive semi-definite, so its determinant is the squared product
    of the diagonal of its Cholesky factor. The factorisation is written out element-wise over
    the batch (21 entries, batch-last), several times faster on a CPU than a batched LAPACK call
    per matrix. Where a pivot is not positive the arm is singular to working precision: 0.
    The permuted views :meth:`FrankaKinematics.jacobian` returns are read without a copy.
    """
    if jacobian.ndim < 2 or jacobian.shape[-2] != 6:
        raise ValueError(
            f"manipulability_from_jacobian: jacobian: expected (..., 6, D) (got {tuple(jacobian.shape)})"
        )
    lead = jacobian.shape[:-2]
    soa = jacobian.reshape(-1, *jacobian.shape[-2:]).permute(1, 2, 0)
    return _manipulability_soa(soa).reshape(lead)
