"""Successful grasp triplets per hour per core: our collector beside a naive scripted collector in the anchor's
settings, measured in the same run, on one core.

- **Ours**: ``g2v_envs.collect.run_worker`` exactly as ``g2v-collect`` runs it (scripted indiscriminate grasps with
  pose control, the bin protocol, HDF5 shard writing included), for a time budget per setting.
- **Naive baseline**: the same choice of where to grasp (the object tried least often in the bin, the highest
  first; the footprint's centre and narrow axis, fingertips 7 cm below the object's top) and the same bin
  protocol, but built the way PyBullet's ``KukaDiverseObjectEnv`` builds a grasp: the world reloaded from URDFs for
  every bin (plane, table, tray, arm, objects), every object dropped with 500 settle substeps, 150 solver
  iterations, every motion with physics and inverse kinematics each substep (approach 300 + descend 300, close
  500, lift 500 substeps), success when an object rose above z = 0.2. Its triplets are kept in memory, not written.

    python benchmarks/collect_throughput.py                    # ~6 minutes
    python benchmarks/collect_throughput.py --seconds 10 --baseline-seconds 20 --settings train:remove
"""

from __future__ import annotations

import os
import platform
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pybullet
import pybullet_data
from pybullet_utils import bullet_client

if __package__ in (None, ""):  # run as `python benchmarks/<name>.py`: `benchmarks` is the checkout's, not installed
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import g2v_envs
from benchmarks.common import parse_script_args, results_path, write_results
from g2v_envs.collect import run_worker
from g2v_envs.objects import MESH_SCALE, mesh_vertices, object_set
from g2v_envs.protocol import CollectConfig
from g2v_envs.shards import package_versions

RESULTS = results_path("collect_throughput")
TARGET_PER_HOUR = 20_000


@dataclass
class Args:
    """Benchmark settings."""

    seconds: float = 60.0
    """budget of our collector per setting (s)"""
    baseline_seconds: float = 150.0
    """budget of the naive baseline (s)"""
    settings: tuple[str, ...] = ("train:remove", "test:remove", "train:return")
    """our collector's settings, ``split:after_grasp``; the baseline runs the first"""
    n_objects: int = 6
    """objects per bin"""
    image_size: int = 64
    """scene and outcome image side (pixels)"""
    grasps_per_bin: int = 10
    """grasp attempts in a bin before the next bin"""
    seed: int = 0
    """seed of the bins (both collectors)"""
    out: Path = RESULTS
    """where the JSON goes"""


@dataclass
class Measurement:
    """One collector's throughput."""

    collector: str
    split: str
    after_grasp: str
    seconds: float
    n_attempts: int
    n_triplets: int
    success_rate: float
    triplets_per_hour_per_core: float


# --------------------------------------------------------------------------------------------------------------
# ours


def measure_ours(split: str, after_grasp: str, args: Args) -> Measurement:
    """Our collector's worker on one core for ``args.seconds`` (a count it cannot reach, so the clock stops it)."""
    config = CollectConfig(n_grasps=10**9, object_split=split, seed=args.seed, n_objects=args.n_objects,
                           image_size=args.image_size, after_grasp=after_grasp, grasps_per_bin=args.grasps_per_bin)
    with tempfile.TemporaryDirectory() as out:
        w = run_worker(out, config, 0, time_limit_s=args.seconds)
    return Measurement("g2v-collect", split, after_grasp, w.seconds, w.n_attempts, w.n_new,
                       w.n_new / max(w.n_attempts, 1), 3600 * w.n_new / w.seconds)


# --------------------------------------------------------------------------------------------------------------
# the naive baseline (pybullet used directly, as pybullet_envs' KukaDiverseObjectEnv does)

# The anchor's arm (pybullet_envs kuka.py): initial joints, motor forces, end-effector link, finger joints.
_JOINTS = (0.006418, 0.413184, -0.011401, -1.589317, 0.005379, 1.137684, -0.006539, 0.000048, -0.299912, 0.0,
           -0.000043, 0.299960, 0.0, -0.000200)
_EE_LINK, _WRIST, _LEFT, _RIGHT, _LEFT_TIP, _RIGHT_TIP = 6, 7, 8, 11, 10, 13
_HOME = np.array([0.537, 0.0, 0.5])
_DOWN = pybullet.getQuaternionFromEuler([0.0, -np.pi, 0.0])
_FINGERTIP_DROP = 0.262  # link 6 above the fingertips, gripper down (g2v_envs/robot.py)
_GRASP_DEPTH, _MIN_TIP = 0.07, 0.015  # as g2v_envs/core.py


class NaiveCollector:
    """A scripted triplet collector with the anchor's physics budget.

    Args:
        split: object split (the paper set's objects, with PyBullet's flat colours).
        n_objects: objects per bin.
        image_size: image side (pixels).
        after_grasp: ``"remove"`` or ``"return"`` (re-drop with 500 settle substeps).
        rng: randomness of the bins.
    """

    def __init__(self, split: str, n_objects: int, image_size: int, after_grasp: str,
                 rng: np.random.Generator) -> None:
        self.p = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        self.ids = [o.object_id for o in object_set("paper", split)]
        self.n_objects, self.size, self.after_grasp, self.rng = n_objects, image_size, after_grasp, rng
        self.view = self.p.computeViewMatrixFromYawPitchRoll([0.23, 0.2, 0.54], 1.0, 245, -56, 0, 2)
        self.proj = self.p.computeProjectionMatrixFOV(20, 1.0, 0.01, 10)

    def render(self, view: list[float] | None = None) -> np.ndarray:
        """An RGB image (TinyRenderer)."""
        _, _, rgba, _, _ = self.p.getCameraImage(self.size, self.size, view or self.view, self.proj,
                                                 renderer=pybullet.ER_TINY_RENDERER)
        return np.asarray(rgba, dtype=np.uint8).reshape(self.size, self.size, 4)[:, :, :3].copy()

    def new_bin(self) -> None:
        """Reload the world from URDFs and drop the objects one by one, 500 substeps each."""
        p = self.p
        p.resetSimulation()
        p.setPhysicsEngineParameter(numSolverIterations=150)
        p.setTimeStep(1.0 / 240.0)
        p.setGravity(0, 0, -10)
        p.setAdditionalSearchPath(pybullet_data.getDataPath())
        p.loadURDF("plane.urdf", [0, 0, -1])
        p.loadURDF("table/table.urdf", [0.5, 0.0, -0.82])
        self.tray = p.loadURDF("tray/tray.urdf", [0.64, 0.075, -0.19], [0, 0, 1, 0])
        self.kuka = p.loadSDF("kuka_iiwa/kuka_with_gripper2.sdf")[0]
        p.resetBasePositionAndOrientation(self.kuka, [-0.1, 0.0, 0.07], [0, 0, 0, 1])
        self.home()
        hit = p.rayTest([0.64, 0.075, 0.5], [0.64, 0.075, -0.5])[0]
        self.floor_z = float(hit[3][2])
        self.offset = self._finger_offset()
        self.bodies: dict[int, int] = {}
        self.attempts: dict[int, int] = {}
        for object_id in self.rng.choice(self.ids, self.n_objects, replace=False):
            name = f"{object_id:03d}"
            path = os.path.join(pybullet_data.getDataPath(), "random_urdfs", name, f"{name}.urdf")
            position, orientation = self._drop_pose()
            self.bodies[int(object_id)] = p.loadURDF(path, position, orientation)
            for _ in range(500):
                p.stepSimulation()

    def _drop_pose(self) -> tuple[list[float], tuple[float, ...]]:
        u = self.rng.random(3)
        return [0.4 + 0.3 * u[0], 0.3 * (u[1] - 0.5), 0.15], pybullet.getQuaternionFromEuler([0, 0, np.pi * u[2]])

    def home(self) -> None:
        """Put the arm in the anchor's initial pose (a joint reset, as its ``reset`` does)."""
        for j, q in enumerate(_JOINTS):
            self.p.resetJointState(self.kuka, j, q)

    def _finger_offset(self) -> np.ndarray:
        lo_l, hi_l = self.p.getAABB(self.kuka, _LEFT_TIP)
        lo_r, hi_r = self.p.getAABB(self.kuka, _RIGHT_TIP)
        centre = 0.25 * (np.add(lo_l, hi_l) + np.add(lo_r, hi_r))
        return centre[:2] - np.asarray(self.p.getLinkState(self.kuka, _EE_LINK)[0])[:2]

    def apply(self, position: np.ndarray, yaw: float, finger: float) -> None:
        """The anchor's ``applyAction``: IK for the end-effector target and position motors, then one substep."""
        p = self.p
        q = p.calculateInverseKinematics(self.kuka, _EE_LINK, list(position), _DOWN)
        for j in range(7):
            p.setJointMotorControl2(self.kuka, j, pybullet.POSITION_CONTROL, targetPosition=q[j], force=200,
                                    maxVelocity=0.35, positionGain=0.3, velocityGain=1)
        p.setJointMotorControl2(self.kuka, _WRIST, pybullet.POSITION_CONTROL, targetPosition=yaw, force=200)
        for j, target, force in ((_LEFT, -finger, 2.0), (_RIGHT, finger, 2.5), (_LEFT_TIP, 0, 2.0),
                                 (_RIGHT_TIP, 0, 2.0)):
            p.setJointMotorControl2(self.kuka, j, pybullet.POSITION_CONTROL, targetPosition=target, force=force)
        p.stepSimulation()

    def grasp_pose(self, object_id: int) -> tuple[float, float, float, float]:
        """Footprint centre, yaw across its narrow axis, and top height (as ``GraspWorld.grasp_pose_of``)."""
        pos, orn = self.p.getBasePositionAndOrientation(self.bodies[object_id])
        rot = np.asarray(self.p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        points = mesh_vertices(object_id) * MESH_SCALE @ rot.T + np.asarray(pos)
        xy = points[:, :2]
        centre = 0.5 * (xy.min(axis=0) + xy.max(axis=0))
        minor = np.linalg.eigh(np.cov((xy - xy.mean(axis=0)).T))[1][:, 0]
        yaw = (-float(np.arctan2(minor[1], minor[0])) + np.pi / 2) % np.pi - np.pi / 2
        return float(centre[0]), float(centre[1]), yaw, float(points[:, 2].max())

    def grasp(self) -> tuple[bool, int, list[np.ndarray]]:
        """One scripted grasp of the object tried least often in this bin, the highest first (as our
        ``ScriptedGrasper``); returns (success, object id, [pre, post, outcome]).
        """
        p = self.p
        pre = self.render()
        target = min(self.bodies, key=lambda o: (self.attempts.get(o, 0), -self.grasp_pose(o)[3], o))
        self.attempts[target] = self.attempts.get(target, 0) + 1
        x, y, yaw, top = self.grasp_pose(target)
        c, s = np.cos(-yaw), np.sin(-yaw)
        ox, oy = self.offset
        ee_xy = np.array([x - (c * ox - s * oy), y - (s * ox + c * oy)])
        tip_z = max(self.floor_z + _MIN_TIP, top - _GRASP_DEPTH)
        above = np.array([ee_xy[0], ee_xy[1], 0.25])
        bottom = np.array([ee_xy[0], ee_xy[1], tip_z + _FINGERTIP_DROP])
        for k in range(300):  # approach
            self.apply(_HOME + (k + 1) / 300 * (above - _HOME), yaw, 0.3)
        for k in range(300):  # descend
            self.apply(above + (k + 1) / 300 * (bottom - above), yaw, 0.3)
        for k in range(500):  # close (the anchor: 0.3 / 100 per substep)
            self.apply(bottom, yaw, max(0.0, 0.3 - 0.003 * (k + 1)))
        for k in range(500):  # lift 1 mm per substep
            self.apply(bottom + np.array([0, 0, 0.001 * (k + 1)]), yaw, 0.0)
        lifted = [o for o, b in self.bodies.items() if p.getBasePositionAndOrientation(b)[0][2] > 0.2]
        ee = np.asarray(p.getLinkState(self.kuka, _EE_LINK)[0])
        outcome = self.render(list(p.computeViewMatrixFromYawPitchRoll(list(ee - [0, 0, 0.3]), 0.6, 90, 10, 0, 2)))
        grasped = lifted[0] if lifted else -1
        if grasped >= 0:
            body = self.bodies.pop(grasped)
            if self.after_grasp == "remove":
                p.removeBody(body)
            else:
                p.resetBasePositionAndOrientation(body, *self._drop_pose())
                self.bodies[grasped] = body
        post = self.render()
        if grasped >= 0 and self.after_grasp == "return":
            for _ in range(500):
                p.stepSimulation()
        self.home()
        return grasped >= 0, grasped, [pre, post, outcome]


def measure_baseline(split: str, after_grasp: str, args: Args) -> Measurement:
    """The naive collector for ``args.baseline_seconds``."""
    naive = NaiveCollector(split, args.n_objects, args.image_size, after_grasp, np.random.default_rng(args.seed))
    triplets: list[list[np.ndarray]] = []
    n_attempts = 0
    start = time.perf_counter()
    # At least one grasp whatever the clock says, as g2v-collect's worker (a loaded machine may spend a short
    # window on the first bin's set-up).
    while n_attempts == 0 or time.perf_counter() - start < args.baseline_seconds:
        naive.new_bin()
        for _ in range(args.grasps_per_bin):
            if not naive.bodies or (n_attempts and time.perf_counter() - start >= args.baseline_seconds):
                break
            success, _, images = naive.grasp()
            n_attempts += 1
            if success:
                triplets.append(images)
    seconds = time.perf_counter() - start
    naive.p.disconnect()
    return Measurement("naive baseline", split, after_grasp, seconds, n_attempts, len(triplets),
                       len(triplets) / max(n_attempts, 1), 3600 * len(triplets) / seconds)


# --------------------------------------------------------------------------------------------------------------
def _line(m: Measurement) -> str:
    return (f"{m.collector:15s} {m.split:5s} {m.after_grasp:6s} {m.triplets_per_hour_per_core:8,.0f} triplets/h/core"
            f"  success {m.success_rate:.2f}  ({m.n_triplets} triplets of {m.n_attempts} grasps in {m.seconds:.0f} s)")


def main(args: Args) -> dict:
    """Measure ours in each setting and the baseline in the first, print a table, write the JSON."""
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core: figures are per core
    settings = [tuple(s.split(":")) for s in args.settings]
    for split, after in settings:
        if split not in ("train", "test") or after not in ("remove", "return"):
            raise ValueError(f"setting {split}:{after}: expected train|test:remove|return")
    rows = []
    for split, after in settings:
        rows.append(measure_ours(split, after, args))
        print(_line(rows[-1]), flush=True)
    baseline = measure_baseline(*settings[0], args)
    print(_line(baseline), flush=True)
    ours = rows[0]
    ratio = ours.triplets_per_hour_per_core / max(baseline.triplets_per_hour_per_core, 1e-9)
    met = ours.triplets_per_hour_per_core >= TARGET_PER_HOUR
    print(f"ratio ours/baseline ({settings[0][0]}, {settings[0][1]}): {ratio:.1f}x; target {TARGET_PER_HOUR:,} "
          f"triplets/h/core: {'met' if met else 'NOT met'}")
    result = {
        "measurements": [asdict(r) for r in [*rows, baseline]],
        "ratio_ours_over_baseline": ratio,
        "target_triplets_per_hour_per_core": TARGET_PER_HOUR,
        "target_met": met,
        "settings": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(args).items()},
        "machine": {"python": platform.python_version(), "cores_used": 1, "cpu_count": os.cpu_count()},
        "versions": package_versions(),
        "version": g2v_envs.__version__,
    }
    write_results("collect_throughput", result, out=args.out, indent=2)
    return result


def parse_args(argv: list[str] | None = None) -> Args:
    """Command-line flags for :class:`Args`."""
    return parse_script_args(Args, "collect_throughput", __doc__, argv)


if __name__ == "__main__":
    main(parse_args())
