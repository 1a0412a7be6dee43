"""The bin: a tray, a pool of pre-loaded object bodies, and the drop-and-settle of a new bin.

Bodies are loaded once and then moved (``resetBasePositionAndOrientation``): loading and removing bodies on every
reset leaks memory in PyBullet and costs most of the anchor's reset time. Bodies out of the bin are parked far
away with mass 0 (static), where they cost the physics nothing.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from g2v_envs.objects import ObjectSpec, textured_urdf
from g2v_envs.sim import Simulator

OBJECT_MASS = 0.1
#: Linear and angular damping of objects while a bin settles (see :meth:`BinScene.settle`).
SETTLE_DAMPING = (2.0, 10.0)
#: Constraint-solver iterations per substep while a bin settles (grasping keeps the simulator's 20): 8 cut a
#: settle substep's cost by ~16 % with the same substeps to rest and the same scripted grasp success (0.84 / 0.86
#: against 0.82 / 0.83 on 100 grasps a split).
SETTLE_SOLVER_ITERATIONS = 8


#: An object box of this size (metres, along any axis) or a top this far above the tray floor is a physics blow-up:
#: the objects are a few centimetres across and the arm reaches ~0.5 m above the floor. A procedural object once
#: reached a finite height of ~4e252 m, and the next descent, timed from the top of what lies under the gripper,
#: asked for that many substeps (a collector worker spun forever).
BLOWN_UP_EXTENT = 2.0


def blown_up(lo: np.ndarray, hi: np.ndarray, floor_z: float) -> bool:
    """Whether an object's box ``lo``-``hi`` is a physics blow-up: non-finite, or finite and absurd (see
    :data:`BLOWN_UP_EXTENT`).
    """
    if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
        return True
    return bool((hi - lo).max() > BLOWN_UP_EXTENT or hi[2] - floor_z > BLOWN_UP_EXTENT)


@dataclass(frozen=True)
class TrayConfig:
    """The tray (metres, world frame): an open box whose floor top is at ``floor_z``."""

    centre_x: float = 0.60
    centre_y: float = 0.02
    half_x: float = 0.17
    half_y: float = 0.19
    floor_z: float = -0.184
    wall_height: float = 0.10
    wall_thickness: float = 0.01
    #: Objects are dropped this far (metres) inside the walls.
    drop_margin: float = 0.05

    def drop_region(self) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) corners in x, y of the area objects are dropped on."""
        m = self.drop_margin
        lo = np.array([self.centre_x - self.half_x + m, self.centre_y - self.half_y + m])
        hi = np.array([self.centre_x + self.half_x - m, self.centre_y + self.half_y - m])
        return lo, hi


#: Resting orientations computed per object (see :func:`stable_orientations`).
N_STABLE_ORIENTATIONS = 12
_STABLE: dict[Path, np.ndarray] = {}  # read from their cache files, by file


def stable_orientations(urdf: Path, object_id: int) -> np.ndarray:
    """``(N_STABLE_ORIENTATIONS, 4)`` quaternions in which the object comes to rest on a flat floor.

    Each is found by dropping the object alone, from a random orientation (seeded by the object id), onto a
    plane in a scratch world and letting it settle; the result is cached beside the object's URDF. Bins drop
    objects in one of these orientations turned by a random yaw, so that a new bin settles in a fraction of the
    substeps a free tumble takes, while objects that land on each other still bounce and slide.
    """
    cache = urdf.with_name(f"stable_orientations_{N_STABLE_ORIENTATIONS}.npy")
    if cache in _STABLE:  # a rebuilt world (every seeded reset) loads its objects again: read each file once
        return _STABLE[cache]
    if cache.exists():
        try:
            _STABLE[cache] = np.load(cache)
            _STABLE[cache].setflags(write=False)
            return _STABLE[cache]
        except (OSError, ValueError):
            pass  # a torn write by a parallel worker: recompute
    rng = np.random.default_rng([2018, 11, object_id])
    sim = Simulator()
    try:
        sim.create_boxes([(1.0, 1.0, 0.01)], [(0.0, 0.0, -0.01)], (1.0, 1.0, 1.0, 1.0))
        body = sim.load_urdf(str(urdf), (0.0, 0.0, 0.3))
        sim.set_damping(body, *SETTLE_DAMPING)
        found = []
        for _ in range(N_STABLE_ORIENTATIONS):
            orn = random_quaternion(rng)
            sim.set_pose(body, (0.0, 0.0, 0.0), orn)
            lo, _ = sim.get_aabb(body)
            sim.set_pose(body, (0.0, 0.0, 0.005 - lo[2]), orn)
            for _ in range(200):
                sim.step(10)
                lin, ang = sim.get_speed(body)
                if lin < 0.005 and ang < 0.05:
                    break
            found.append(sim.get_pose(body)[1])
    finally:
        sim.close()
    result = np.asarray(found)
    tmp = cache.with_name(f".{cache.name}.{os.getpid()}.tmp.npy")
    np.save(tmp, result)
    os.replace(tmp, cache)
    return result


def yaw_quaternion(yaw: float) -> np.ndarray:
    """Quaternion (x, y, z, w) of a turn by ``yaw`` (radians) about the world's vertical."""
    return np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])


def quaternion_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` of (x, y, z, w) quaternions (``b`` applied first)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ])


def random_quaternion(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random rotation as a quaternion (x, y, z, w) (Shoemake's method)."""
    u1, u2, u3 = rng.random(3)
    a, b = np.sqrt(1 - u1), np.sqrt(u1)
    return np.array([a * np.sin(2 * np.pi * u2), a * np.cos(2 * np.pi * u2), b * np.sin(2 * np.pi * u3),
                     b * np.cos(2 * np.pi * u3)])


class BinScene:
    """Tray plus object pool in one simulator.

    Args:
        sim: the env's simulator (the world must already hold nothing of this scene).
        tray: tray geometry.
    """

    def __init__(self, sim: Simulator, tray: TrayConfig | None = None) -> None:
        self.sim = sim
        self.tray = tray or TrayConfig()
        self.tray_body = self._build_tray()
        self._pool: dict[int, int] = {}  # object id -> body id
        self._stable: dict[int, np.ndarray] = {}  # object id -> resting orientations
        self._park_slot: dict[int, int] = {}
        #: Object ids now in the bin, in drop order.
        self.in_bin: list[int] = []

    def _build_tray(self) -> int:
        t = self.tray
        w, h = t.wall_thickness, t.wall_height
        x, y, z = t.centre_x, t.centre_y, t.floor_z
        return self.sim.create_boxes(
            half_extents=[
                (t.half_x + w, t.half_y + w, 0.01),
                (w, t.half_y + w, h / 2), (w, t.half_y + w, h / 2),
                (t.half_x + w, w, h / 2), (t.half_x + w, w, h / 2),
            ],
            positions=[
                (x, y, z - 0.01),
                (x - t.half_x - w, y, z + h / 2), (x + t.half_x + w, y, z + h / 2),
                (x, y - t.half_y - w, z + h / 2), (x, y + t.half_y + w, z + h / 2),
            ],
            rgba=(0.55, 0.55, 0.57, 1.0),
        )

    # ------------------------------------------------------------------------------------------------------
    @property
    def n_pooled(self) -> int:
        """Number of object bodies loaded in the world."""
        return len(self._pool)

    def body_of(self, object_id: int) -> int:
        """Body id of a pooled object."""
        return self._pool[object_id]

    def object_of_body(self) -> dict[int, int]:
        """Map body id -> object id of every pooled object."""
        return {b: o for o, b in self._pool.items()}

    def ensure_loaded(self, spec: ObjectSpec) -> int:
        """Load an object into the pool (once) and return its body id, parked."""
        if spec.object_id in self._pool:
            return self._pool[spec.object_id]
        urdf, png = textured_urdf(spec)
        self._stable[spec.object_id] = stable_orientations(urdf, spec.object_id)
        body = self.sim.load_urdf(str(urdf), (0.0, 0.0, -10.0))
        self.sim.apply_texture(body, str(png))
        self._pool[spec.object_id] = body
        self._park_slot[spec.object_id] = len(self._park_slot)
        self.park(spec.object_id)
        return body

    def park(self, object_id: int) -> None:
        """Take an object out of the world's way (static, far from everything)."""
        body = self._pool[object_id]
        slot = self._park_slot[object_id]
        self.sim.set_mass(body, 0.0)
        self.sim.set_visible(body, False)
        self.sim.set_pose(body, (20.0 + 0.5 * (slot % 40), 20.0 + 0.5 * (slot // 40), 0.0), (0.0, 0.0, 0.0, 1.0))
        if object_id in self.in_bin:
            self.in_bin.remove(object_id)

    def clear(self) -> None:
        """Park every object of the bin."""
        for object_id in list(self.in_bin):
            self.park(object_id)

    # ------------------------------------------------------------------------------------------------------
    def drop(self, object_ids: list[int], rng: np.random.Generator) -> None:
        """Drop objects into the bin at random poses; call :meth:`settle` afterwards.

        Each object starts just above whatever lies under its bounding box (the floor, or an object dropped
        before it in this call), so that objects fall millimetres, not the anchor's 33 cm one at a time, and
        settling takes a fraction of the substeps. They still bounce onto each other where they overlap.
        """
        lo_xy, hi_xy = self.tray.drop_region()
        placed: list[tuple[np.ndarray, np.ndarray]] = []  # AABBs of objects dropped in this call
        for object_id in object_ids:
            body = self._pool[object_id]
            xy = lo_xy + (hi_xy - lo_xy) * rng.random(2)
            resting = self._stable[object_id]
            orn = quaternion_multiply(yaw_quaternion(rng.uniform(-np.pi, np.pi)), resting[rng.integers(len(resting))])
            self.sim.set_pose(body, (float(xy[0]), float(xy[1]), 1.0), orn)
            lo, hi = self.sim.get_aabb(body)
            base = self.tray.floor_z
            for other_lo, other_hi in placed:
                if lo[0] < other_hi[0] and other_lo[0] < hi[0] and lo[1] < other_hi[1] and other_lo[1] < hi[1]:
                    base = max(base, float(other_hi[2]))
            dz = base + 0.002 - lo[2]
            self.sim.set_mass(body, OBJECT_MASS)
            self.sim.set_visible(body, True)
            self.sim.set_pose(body, (float(xy[0]), float(xy[1]), 1.0 + dz), orn)
            placed.append((lo + [0, 0, dz], hi + [0, 0, dz]))
            if object_id not in self.in_bin:
                self.in_bin.append(object_id)

    def settle(self, max_substeps: int = 400, check_every: int = 10, speed: float = 0.04) -> int:
        """Simulate until every object in the bin is at rest (or out of the tray); returns substeps used.

        At rest means below ``speed`` m/s and ten times that in rad/s (0.04 stopped ~20 substeps earlier than 0.02
        with the same grasp success; settling at twice the substep length halved this cost but cost 5-10 points
        of scripted grasp success).
        """
        bodies = [self._pool[o] for o in self.in_bin]
        # Heavy damping while objects come to rest: tumbling and rocking die out in a fraction of the time;
        # grasping runs with Bullet's default damping.
        for b in bodies:
            self.sim.set_damping(b, SETTLE_DAMPING[0], SETTLE_DAMPING[1])
        self.sim.set_solver_iterations(SETTLE_SOLVER_ITERATIONS)
        n = 0
        try:
            while n < max_substeps:
                self.sim.step(check_every)
                n += check_every
                if all(max(lin, 0.1 * ang) < speed for lin, ang in map(self.sim.get_speed, bodies)):
                    break
        finally:
            self.sim.set_solver_iterations()
            for b in bodies:
                self.sim.set_damping(b, 0.04, 0.04)
        return n

    def drop_out_of_bin(self) -> list[int]:
        """Objects that left the tray (fell over a wall), or whose pose the physics blew up (non-finite, or finite
        with a box larger than :data:`BLOWN_UP_EXTENT` or a top that far above the floor: no grasp could aim at it,
        and a descent from its top would never end); they are parked and returned.
        """
        t = self.tray
        gone = []
        for object_id in list(self.in_bin):
            lo, hi = self.sim.get_aabb(self._pool[object_id])
            if blown_up(lo, hi, t.floor_z):
                self.park(object_id)
                gone.append(object_id)
                continue
            pos = 0.5 * (lo + hi)  # the mesh origin is not its centre
            outside = abs(pos[0] - t.centre_x) > t.half_x or abs(pos[1] - t.centre_y) > t.half_y
            if outside or hi[2] < t.floor_z:
                self.park(object_id)
                gone.append(object_id)
        return gone

    def top_height_near(self, xy: np.ndarray, radius: float) -> float:
        """Highest point (metres) of the objects and walls within ``radius`` of ``xy`` (the floor if none)."""
        t = self.tray
        top = t.floor_z
        near_x = abs(xy[0] - t.centre_x) > t.half_x - radius
        near_y = abs(xy[1] - t.centre_y) > t.half_y - radius
        if near_x or near_y:
            top = t.floor_z + t.wall_height
        for object_id in self.in_bin:
            lo, hi = self.sim.get_aabb(self._pool[object_id])
            if lo[0] - radius <= xy[0] <= hi[0] + radius and lo[1] - radius <= xy[1] <= hi[1] + radius:
                top = max(top, float(hi[2]))
        return top
