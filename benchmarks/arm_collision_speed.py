"""Time one whole-arm collision evaluation per MPC node: the Panda, its default spheres, 3 obstacles.

Prints, in microseconds per call (CPU time, the minimum over batches of 200
calls, and the median wall time; the three measured interleaved in one run): the pinocchio pass alone
(computeJointJacobians), SphereModel.centers_and_jacobians,
ArmCollision.pair_distances_and_jacobians (the fused kernel: every obstacle in
one batched expression) and its per-obstacle reference
(pair_distances_and_jacobians_reference), the numpy work beyond the
pinocchio pass (the difference), and the compiled row that the MPC uses
(svmpc.control.native_arm_rows: every pair, the 8 nearest kept, their Jacobians;
called from Python with its own pinocchio pass and data, so an upper bound of its
cost inside a node), when it can be built.  The finger joints are locked at 0.

Run:  .venv/bin/python benchmarks/arm_collision_speed.py [--repeats 20000] [--seed 0] [--table]
(--table adds a table plane: the obstacle kinds of examples/arms/panda_table.toml)
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import pinocchio as pin

from svmpc.geometry.arm_collision import ArmCollision
from svmpc.geometry.arm_spheres import SphereModel, default_spheres
from svmpc.geometry.solid_shapes import Cylinder, HalfSpace, OrientedBox, Sphere, rotation_from_rpy
from svmpc.systems.robot_descriptions import load_collision_model, load_urdf_model, robot_description

OBSTACLES = (
    OrientedBox((0.5, -0.3, 0.3), (0.1, 0.15, 0.2), rotation_from_rpy(0.0, 0.0, 0.4)),
    Cylinder.vertical((0.45, 0.35), 0.08, 0.0, 0.6),
    Sphere((0.35, 0.0, 0.8), 0.1),
)


def panda_arm() -> tuple[pin.Model, pin.GeometryModel]:
    """The 7-joint Panda (fingers locked at 0) and its collision geometry."""
    description = robot_description("panda")
    full = load_urdf_model(description)
    geometry = load_collision_model(description, full)
    locked = [full.getJointId(name) for name in description.tool_joints]
    model, geometry = pin.buildReducedModel(full, geometry, locked, pin.neutral(full))
    return model, geometry


def _per_call_us(function, q_samples: np.ndarray, batches: int, batch: int = 200) -> tuple[float, float]:
    """(min over batches of the CPU time per call, median wall time per call), microseconds.

    The CPU time (time.process_time) leaves out the time the process waits for a
    core, so it is the steadier figure on a shared machine; the minimum over
    batches is the least disturbed one.
    """
    cpu, wall = np.empty(batches), np.empty(batches)
    for b in range(batches):
        qs = q_samples[(b * batch + np.arange(batch)) % len(q_samples)]
        c0, w0 = time.process_time(), time.perf_counter()
        for q in qs:
            function(q)
        cpu[b], wall[b] = time.process_time() - c0, time.perf_counter() - w0
    return float(cpu.min() / batch * 1e6), float(np.median(wall) / batch * 1e6)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=20000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--table", action="store_true", help="add the table plane z = 0 as a fourth obstacle")
    args = parser.parse_args()
    obstacles = OBSTACLES + ((HalfSpace.table_top(0.0),) if args.table else ())
    model, geometry = panda_arm()
    spheres = SphereModel(model, default_spheres(model, geometry))
    collision = ArmCollision(spheres, obstacles)
    rng = np.random.default_rng(args.seed)
    q_samples = rng.uniform(model.lowerPositionLimit, model.upperPositionLimit, size=(256, model.nq))
    data = model.createData()
    pinocchio_pass = lambda q: pin.computeJointJacobians(model, data, q)  # noqa: E731
    functions = {"pinocchio computeJointJacobians": pinocchio_pass,
                 "SphereModel.centers_and_jacobians": spheres.centers_and_jacobians,
                 "ArmCollision.pair_distances_and_jacobians": collision.pair_distances_and_jacobians,
                 "  per-obstacle reference (before the fusion)": collision.pair_distances_and_jacobians_reference}
    compiled = _compiled_row(model, collision)
    if compiled is not None:
        functions["compiled row (8 nearest, calc + calcDiff)"] = compiled
    for function in functions.values():
        _per_call_us(function, q_samples, 5)  # warm-up
    rounds = 5  # interleaved, so that machine load affects them alike
    cpu = {name: [] for name in functions}
    wall = {name: [] for name in functions}
    for _ in range(rounds):
        for name, function in functions.items():
            c, w = _per_call_us(function, q_samples, max(args.repeats // (rounds * 200), 1))
            cpu[name].append(c)
            wall[name].append(w)
    print(f"Panda: nv={model.nv}, {spheres.size} spheres x {len(obstacles)} obstacles = {collision.pair_count} pairs; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"{'':44s} {'CPU us (min)':>12s} {'wall us (median)':>17s}")
    for name in functions:
        print(f"{name:44s} {min(cpu[name]):12.1f} {float(np.median(wall[name])):17.1f}")
    base, pairs = min(cpu["pinocchio computeJointJacobians"]), min(cpu["ArmCollision.pair_distances_and_jacobians"])
    reference = min(cpu["  per-obstacle reference (before the fusion)"])
    print(f"numpy work beyond the pinocchio pass (CPU): {pairs - base:.1f} us per call "
          f"(per-obstacle reference: {reference - base:.1f} us)")

def _compiled_row(model: pin.Model, collision: ArmCollision):
    """q -> the compiled sphere rows' (r, Rx, Ru) at (q, 0), or None where they cannot be built."""
    import crocoddyl

    from svmpc.control.native_arm_rows import ArmRowFactory
    from svmpc.systems.c_code import NativeBuildError

    try:
        factory = ArmRowFactory(collision)
    except NativeBuildError as exc:
        print(f"(compiled row not measured: {exc})")
        return None
    state = crocoddyl.StateMultibody(model)
    row = factory.collision(state, model.nv, 8, 1.0)
    zeros = np.zeros(model.nv)
    return lambda q: factory.module.evaluate_residual(row, np.concatenate([q, zeros]), zeros)


if __name__ == "__main__":
    main()
