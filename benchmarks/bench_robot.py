"""Benchmark: the robot side of one MPC step (500 particles x 30 steps = 15,000 configurations).

Usage::

    python benchmarks/bench_robot.py [--json] [--repeats 15] [--particles 500] [--horizon 30]
        [--threads 1]

Times, in this one process (median of ``--repeats`` runs, variants interleaved so load from other
processes hits all of them alike):

* forward kinematics: ``FrankaKinematics.forward`` (TCP pose + sphere centres) vs.
  pytorch_kinematics' ``forward_kinematics`` of pybullet's Panda URDF (all link frames);
* Jacobian: ``FrankaKinematics.jacobian`` vs. pytorch_kinematics' ``jacobian``; manipulability;
* human distance (coarse and fine sphere models, human reaching near the gripper): the exact
  reference vs. the fused numba kernel and the culled torch path;
* self-collision distance: the same three.

The particles are MPPI-like: joint accelerations drawn per particle and step (std ``--acc-std``
rad/s^2) and integrated from the stir pose, so their spread grows along the horizon.
Ratios are baseline time / our time (above 1: ours is faster).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable

import torch

from manicast.planner.bench import reaching_person_joints
from manicast.robot import (
    FRANKA_COARSE_SPHERES,
    FRANKA_SPHERES,
    FrankaKinematics,
    HumanCapsules,
    SelfCollisionDistance,
    SphereCapsuleDistance,
    _kernels,
)


def rollouts(kin: FrankaKinematics, k: int, h: int, acc_std: float, seed: int = 0) -> torch.Tensor:
    """``(K, H, 7)`` joint plans integrated from random accelerations around the stir pose."""
    g = torch.Generator().manual_seed(seed)
    dt = 0.02
    acc = acc_std * torch.randn(k, h, 7, generator=g)
    q = kin.stir_pose + torch.cumsum(torch.cumsum(acc, dim=1) * dt, dim=1) * dt
    return torch.maximum(torch.minimum(q, kin.limits.q_max), kin.limits.q_min)


def human_near(kin: FrankaKinematics, horizon: int) -> HumanCapsules:
    """A person facing the robot whose right hand reaches from 0.45 m to 0.1 m of the gripper."""
    ee = kin.forward(kin.stir_pose[None]).ee_pos[0]
    joints, waist = reaching_person_joints(ee.double().numpy(), 0.45)
    dtype = kin.stir_pose.dtype
    return HumanCapsules.from_forecast(
        torch.as_tensor(joints, dtype=dtype), torch.as_tensor(waist, dtype=dtype), horizon=horizon, dt=0.02
    )


def timeit(fns: dict[str, Callable[[], object]], repeats: int) -> dict[str, dict[str, float]]:
    """Median wall-clock and process-CPU milliseconds per call of each function, interleaved.

    On a shared machine the CPU time (all threads of this process) is the steadier number: it
    leaves out the time other processes hold the cores.
    """
    for fn in fns.values():
        fn()
    wall: dict[str, list[float]] = {name: [] for name in fns}
    cpu: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            t0, c0 = time.perf_counter(), time.process_time()
            fn()
            cpu[name].append((time.process_time() - c0) * 1e3)
            wall[name].append((time.perf_counter() - t0) * 1e3)
    return {
        name: {"wall": statistics.median(wall[name]), "cpu": statistics.median(cpu[name])} for name in fns
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--particles", type=int, default=500)
    parser.add_argument("--horizon", type=int, default=30)
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--acc-std", type=float, default=1.0)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    k, h = args.particles, args.horizon
    results: dict[str, dict[str, dict[str, float]]] = {}

    import logging

    import pybullet_data
    import pytorch_kinematics as pk

    logging.getLogger("pytorch_kinematics").setLevel(logging.ERROR)
    urdf = f"{pybullet_data.getDataPath()}/franka_panda/panda.urdf"
    with open(urdf, "rb") as f:
        chain = pk.build_serial_chain_from_urdf(f.read(), "panda_hand")
    fine = FrankaKinematics(spheres=FRANKA_SPHERES)
    coarse = FrankaKinematics(spheres=FRANKA_COARSE_SPHERES)
    q = rollouts(fine, k, h, args.acc_std)
    flat = q.reshape(-1, 7).contiguous()
    results["forward kinematics"] = timeit(
        {
            "pytorch_kinematics": lambda: chain.forward_kinematics(flat, end_only=False),
            "ours, fine spheres": lambda: fine.forward(q),
            "ours, coarse spheres": lambda: coarse.forward(q),
        },
        args.repeats,
    )
    tcp = torch.tensor([0.0, 0.0, 0.1034])
    results["jacobian"] = timeit(
        {
            "pytorch_kinematics": lambda: chain.jacobian(flat, locations=tcp),
            "ours": lambda: fine.jacobian(q),
            "ours + manipulability": lambda: fine.manipulability(q),
        },
        args.repeats,
    )
    caps = human_near(fine, h)
    for kin in (coarse, fine):
        spheres = kin.forward(q).spheres
        name = kin.sphere_model.name
        dist = SphereCapsuleDistance(kin.sphere_model, margin=0.3, backend="torch")
        fns: dict[str, Callable[[], object]] = {
            "reference": lambda d=dist, s=spheres: d.reference(s, caps),
            "torch culled": lambda d=dist, s=spheres: d(s, caps),
        }
        if _kernels.AVAILABLE:
            nb = SphereCapsuleDistance(kin.sphere_model, margin=0.3, backend="numba")
            fns["numba fused"] = lambda d=nb, s=spheres: d(s, caps)
        results[f"human distance ({name}, {len(kin.sphere_model.moving)} spheres x 7 capsules)"] = timeit(
            fns, max(3, args.repeats // 3)
        )
        selfd = SelfCollisionDistance(kin.sphere_model, margin=0.05, backend="torch")
        fns = {
            "reference": lambda d=selfd, s=spheres: d.reference(s),
            "torch culled": lambda d=selfd, s=spheres: d(s),
        }
        if _kernels.AVAILABLE:
            nb_self = SelfCollisionDistance(kin.sphere_model, margin=0.05, backend="numba")
            fns["numba fused"] = lambda d=nb_self, s=spheres: d(s)
        results[f"self-collision ({name}, {selfd.num_pairs} pairs)"] = timeit(fns, max(3, args.repeats // 3))
    min_dist = SphereCapsuleDistance(FRANKA_COARSE_SPHERES).reference(coarse.forward(q).spheres, caps)
    if args.json:
        print(json.dumps({"config": vars(args), "ms": results}, indent=2))
        return 0
    print(
        f"{k} particles x {h} steps = {k * h} configurations, {args.threads} torch thread(s), "
        f"numba {'on' if _kernels.AVAILABLE else 'absent'}; human-robot distance over the batch: "
        f"min {min_dist.min().item():.3f} m, median {min_dist.median().item():.3f} m"
    )
    print("median ms per call: wall clock | process CPU time; ratio = baseline / ours (CPU time)")
    for section, times in results.items():
        base_name = next(iter(times))
        base = times[base_name]["cpu"]
        print(f"\n{section}")
        for name, ms in times.items():
            ratio = "" if name == base_name else f"   x{base / ms['cpu']:6.1f} vs {base_name}"
            print(f"  {name:24s} {ms['wall']:9.2f} | {ms['cpu']:9.2f}{ratio}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
