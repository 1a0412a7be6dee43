"""What one physics substep of a grasping bin costs, and what in it: the floor of the physics' speed levers.

A pose grasp is ~88 % physics (``benchmarks/studies/profile_grasp.py``: ~560 substeps a grasp at 0.22-0.6 ms). This
takes seeded bins of ``g2v/KukaBinGrasp-v0`` (five objects, at rest after their drop) and times ``stepSimulation`` from
the same saved state under variants that say where a substep's time goes (each variant restores the state and the
objects' dynamics after itself; variants are interleaved bin by bin, so a ratio is measured side by side):

- ``as is``: the bin at rest, the arm away (what every substep of a grasp pays before the gripper touches);
- ``objects static``: the objects made static (mass 0): the arm and the tray alone, what no contact work costs;
- ``objects asleep``: Bullet's sleeping forced on the resting objects (they wake when something active touches
  them: a gripper's contact wakes the island of objects touching it);
- ``1 solver iteration``: the constraint solver at 1 iteration instead of the grasp's 20;
- ``objects as one convex hull``: each object's collision shape rebuilt as one convex hull of its mesh instead of
  the compound of the mesh's parts that pybullet builds (the same mass, pose and friction; a physics change);

and, from PyBullet's own profiler (``STATE_LOGGING_PROFILE_TIMINGS``) on the ``as is`` state, microseconds a substep
in collision detection and in the constraint solver, with the contact constraints set up a substep. Writes
``benchmarks/studies/results/substep_cost.json``.

    python benchmarks/studies/substep_cost.py [--bins 10 --substeps 200]
"""

from __future__ import annotations

import json
import re
import sys
import tempfile
import time
from collections import defaultdict
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pybullet

if __package__ in (None, ""):  # run as `python benchmarks/studies/<name>.py`: the checkout's root on the path
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import g2v_envs  # noqa: F401  (registers the ids)
from benchmarks.common import STUDIES_RESULTS, results_path, write_results
from benchmarks.studies.flags import parse_script_args

RESULTS = results_path("substep_cost", STUDIES_RESULTS)
VARIANTS = ("as is", "objects static", "objects asleep", "1 solver iteration", "objects as one convex hull")


@dataclass
class Args:
    """Benchmark settings."""

    bins: int = 10
    """seeded bins"""
    substeps: int = 200
    """substeps timed a variant a bin"""
    n_objects: int = 5
    """objects a bin"""
    seed: int = 0
    """first bin seed"""
    out: Path = RESULTS
    """where the JSON goes"""


def _timed(client: Any, n: int) -> float:
    state = client.saveState()
    t0 = time.perf_counter()
    for _ in range(n):
        client.stepSimulation()
    seconds = time.perf_counter() - t0
    client.restoreState(state)
    client.removeState(state)
    return 1e3 * seconds / n


def _hull_body(client: Any, body: int) -> int:
    """A copy of ``body`` (one link) whose collision shape is one convex hull of its mesh's vertices."""
    shapes = client.getCollisionShapeData(body, -1)
    mesh = shapes[0][4].decode() if isinstance(shapes[0][4], bytes) else shapes[0][4]
    scale = list(shapes[0][3])
    dyn = client.getDynamicsInfo(body, -1)
    pos, orn = client.getBasePositionAndOrientation(body)
    shape = client.createCollisionShape(pybullet.GEOM_MESH, fileName=mesh, meshScale=scale)
    copy = client.createMultiBody(baseMass=dyn[0], baseCollisionShapeIndex=shape, basePosition=pos,
                                  baseOrientation=orn, baseInertialFramePosition=dyn[3],
                                  baseInertialFrameOrientation=dyn[4])
    client.changeDynamics(copy, -1, lateralFriction=dyn[1], localInertiaDiagonal=dyn[2])
    return int(copy)


def measure_bin(env: gym.Env, seed: int, n: int) -> dict[str, float]:
    """Milliseconds a substep under each variant, for the bin of ``seed``."""
    env.reset(seed=seed)
    world = env.unwrapped.world  # type: ignore[attr-defined]
    client, scene = world.sim.client, world.scene
    bodies = [scene.body_of(o) for o in scene.in_bin]
    masses = [client.getDynamicsInfo(b, -1)[0] for b in bodies]
    out = {"as is": _timed(client, n)}
    for b in bodies:
        client.changeDynamics(b, -1, mass=0.0)
    out["objects static"] = _timed(client, n)
    for b, m in zip(bodies, masses, strict=True):
        client.changeDynamics(b, -1, mass=m)
    for b in bodies:
        client.changeDynamics(b, -1, activationState=pybullet.ACTIVATION_STATE_ENABLE_SLEEPING)
        client.changeDynamics(b, -1, activationState=pybullet.ACTIVATION_STATE_SLEEP)
    out["objects asleep"] = _timed(client, n)
    for b in bodies:
        client.changeDynamics(b, -1, activationState=pybullet.ACTIVATION_STATE_WAKE_UP)
        client.changeDynamics(b, -1, activationState=pybullet.ACTIVATION_STATE_DISABLE_SLEEPING)
    client.setPhysicsEngineParameter(numSolverIterations=1)
    out["1 solver iteration"] = _timed(client, n)
    world.sim.set_solver_iterations()
    # one convex hull an object: copies in the objects' places, the originals parked out of the way meanwhile
    saved = [client.getBasePositionAndOrientation(b) for b in bodies]
    copies = [_hull_body(client, b) for b in bodies]
    for i, b in enumerate(bodies):
        client.changeDynamics(b, -1, mass=0.0)
        client.resetBasePositionAndOrientation(b, [30.0 + i, 30.0, 0.0], [0, 0, 0, 1])
    out["objects as one convex hull"] = _timed(client, n)
    for c in copies:
        client.removeBody(c)
    for b, m, (p, q) in zip(bodies, masses, saved, strict=True):
        client.resetBasePositionAndOrientation(b, p, q)
        client.changeDynamics(b, -1, mass=m)
    world.rebuild()  # the env's own world again (the copies' shapes freed)
    return out


def engine_profile(env: gym.Env, seed: int, n: int) -> dict[str, float]:
    """PyBullet's profiler on the bin of ``seed`` at rest: microseconds a substep by phase, and counts a substep."""
    env.reset(seed=seed)
    client = env.unwrapped.world.sim.client  # type: ignore[attr-defined]
    with tempfile.TemporaryDirectory() as tmp:
        log = client.startStateLogging(pybullet.STATE_LOGGING_PROFILE_TIMINGS, str(Path(tmp) / "profile.json"))
        for _ in range(n):
            client.stepSimulation()
        client.stopStateLogging(log)
        files = sorted(Path(tmp).glob("profile.json*"))
        text = files[0].read_text()
    try:
        events = json.loads(text)["traceEvents"]
    except json.JSONDecodeError:  # a log cut before its closing brackets
        events = json.loads(text.rstrip().rstrip(",") + "]}")["traceEvents"]
    total: dict[str, float] = defaultdict(float)
    count: dict[str, int] = defaultdict(int)
    stack: list[tuple[str, float]] = []
    for e in events:
        name = re.sub(r"\d+$", "", e["name"])
        if e["ph"] == "B":
            stack.append((name, float(e["ts"])))
        elif e["ph"] == "E" and stack:
            start_name, t0 = stack.pop()
            total[start_name] += float(e["ts"]) - t0
            count[start_name] += 1
    wanted = {"internalSingleStepSimulation": "substep_us", "performDiscreteCollisionDetection": "collision_us",
              "processIslands": "solver_us", "updateAabbs": "aabbs_us"}
    out = {label: total[name] / n for name, label in wanted.items()}
    out["contact_constraints_per_substep"] = count["setupMultiBodyContactConstraint"] / n
    out["friction_constraints_per_substep"] = count["addMultiBodyFrictionConstraint"] / n
    out["compound_leaf_pairs_per_substep"] = count["btCompoundCompoundLeafCallback::Process"] / n
    return out


def main(args: Args) -> dict[str, Any]:
    """Measure, print and write."""
    env = gym.make("g2v/KukaBinGrasp-v0", control="pose", n_objects=args.n_objects, image_size=64,
                   disable_env_checker=True)
    try:
        per_bin = [measure_bin(env, args.seed + b, args.substeps) for b in range(args.bins)]
        profile = engine_profile(env, args.seed, args.substeps)
    finally:
        env.close()
    ms = {v: float(np.mean([r[v] for r in per_bin])) for v in VARIANTS}
    for v in VARIANTS:
        print(f"{v:28s} {ms[v]:.3f} ms a substep ({ms['as is'] / ms[v]:.2f}x faster than as is)", flush=True)
    print("engine profile (us a substep): " + ", ".join(f"{k} {v:.1f}" for k, v in profile.items()), flush=True)
    result = {"ms_per_substep": ms, "speedup_over_as_is": {v: ms["as is"] / ms[v] for v in VARIANTS},
              "per_bin": per_bin, "engine_profile": profile,
              "settings": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(args).items()}}
    write_results("substep_cost", result, out=args.out)
    return result


if __name__ == "__main__":
    main(parse_script_args(Args, "substep_cost", __doc__))
