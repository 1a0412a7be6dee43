"""The simulator adapter: the only module of the project that imports pybullet.

Every env owns one :class:`Simulator`, which owns one ``BulletClient`` (never pybullet's global connection), so
two envs in one process never share a world. The rest of the package talks to the engine only through this class,
in metres, radians and the world frame, with quaternions as ``(x, y, z, w)``.
"""

from __future__ import annotations

import ctypes
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np


@contextmanager
def quiet_output() -> Iterator[None]:
    """Send what C code prints to stdout and stderr (file descriptors 1 and 2) to /dev/null meanwhile: pybullet
    prints ``argv[0]=`` (stdout) and its build time (stderr) at every connection. Python exceptions still reach
    the caller. A no-op where the streams have no file descriptors.
    """
    try:
        sys.stdout.flush()
        sys.stderr.flush()
        saved = [(fd, os.dup(fd)) for fd in (1, 2)]
    except (OSError, ValueError, AttributeError):
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd, _ in saved:
            os.dup2(devnull, fd)
        yield
    finally:
        ctypes.CDLL(None).fflush(None)  # C's buffered output goes to /dev/null, not to the restored streams
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)


with quiet_output():
    import pybullet
import pybullet_data  # noqa: E402 - after the quiet import of pybullet
from pybullet_utils import bullet_client  # noqa: E402

#: A point, vector or quaternion: a sequence or an array of floats.
Floats = Sequence[float] | np.ndarray
Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

#: Timestep of the physics (s): the anchor's 1/240 (1/120 halved the cost but lost grasp success).
TIME_STEP = 1.0 / 240.0


class _BoundClient(bullet_client.BulletClient):
    """A ``BulletClient`` that binds each pybullet function to its physics client once: the stock one builds a
    ``functools.partial`` on every attribute access (~1.5 us, some 1,500 times a grasp).
    """

    def __getattr__(self, name: str) -> object:
        attribute = super().__getattr__(name)
        if name != "disconnect":  # the stock client marks itself disconnected on that lookup
            self.__dict__[name] = attribute
        return attribute


@dataclass(frozen=True)
class RenderResult:
    """One camera image.

    Attributes:
        rgb: ``(H, W, 3)`` uint8 colour image.
        segmentation: ``(H, W)`` int32 body unique id per pixel (-1 for background).
        depth: ``(H, W)`` float32 depth of each pixel along the camera's optical axis (metres; the far plane where
            nothing is).
    """

    rgb: np.ndarray
    segmentation: np.ndarray
    depth: np.ndarray


class Simulator:
    """A private PyBullet world.

    Args:
        use_gui: open a GUI window (``render_mode="human"``); DIRECT (headless) otherwise.
        n_solver_iterations: constraint-solver iterations per substep (the anchor's 150 cost speed and bought no
            measurable grasp success over 20).
    """

    def __init__(self, use_gui: bool = False, n_solver_iterations: int = 20) -> None:
        mode = pybullet.GUI if use_gui else pybullet.DIRECT
        with quiet_output():
            self._client: bullet_client.BulletClient | None = _BoundClient(connection_mode=mode)
        self._colours: dict[int, list[tuple[int, tuple[float, ...]]]] = {}
        self._hidden: set[int] = set()
        #: Physics substeps run so far (a cost counter for benchmarks and tests).
        self.substeps = 0
        #: Bumped by every call that can move or change a body (stepping, teleports of bases and joints, loading,
        #: textures, a reset): two renders at the same version, camera and :attr:`hidden` bodies are the same image.
        self.version = 0
        #: Called after every :meth:`step` (a video recorder hooks in here); None: nothing.
        self.step_hook: Callable[[], None] | None = None
        self.use_gui = use_gui
        self.data_path = pybullet_data.getDataPath()
        self.n_solver_iterations = n_solver_iterations
        self._configure()

    # ----------------------------------------------------------------------------------------------------------
    # lifetime
    @property
    def client(self) -> bullet_client.BulletClient:
        """The live client; raises once the simulator is closed."""
        if self._client is None:
            raise RuntimeError("the simulator is closed: create a new env instead of reusing a closed one")
        return self._client

    @property
    def is_connected(self) -> bool:
        """Whether the world is still alive."""
        return self._client is not None

    def _configure(self) -> None:
        c = self.client
        c.setAdditionalSearchPath(self.data_path)
        c.setTimeStep(TIME_STEP)
        c.setGravity(0.0, 0.0, -10.0)
        c.setPhysicsEngineParameter(numSolverIterations=self.n_solver_iterations, deterministicOverlappingPairs=1)
        if self.use_gui:
            c.configureDebugVisualizer(pybullet.COV_ENABLE_GUI, 0)

    def reset_world(self) -> None:
        """Empty the world, freeing every shape and texture (``removeBody`` alone leaks memory)."""
        self.version += 1
        self.client.resetSimulation()
        self._colours.clear()
        self._hidden.clear()
        self._configure()

    def close(self) -> None:
        """Release the client; calling it again is harmless."""
        if self._client is not None:
            try:
                self._client.disconnect()
            finally:
                self._client = None

    # ----------------------------------------------------------------------------------------------------------
    # bodies
    def load_urdf(
        self, file_name: str, position: Vec3 = (0.0, 0.0, 0.0), orientation: Quat = (0.0, 0.0, 0.0, 1.0),
        use_fixed_base: bool = False,
    ) -> int:
        """Load a URDF file (path relative to ``pybullet_data`` or absolute) and return its body id."""
        self.version += 1
        return int(self.client.loadURDF(file_name, position, orientation, useFixedBase=use_fixed_base))

    def load_sdf(self, file_name: str) -> list[int]:
        """Load an SDF file and return its body ids."""
        self.version += 1
        return [int(b) for b in self.client.loadSDF(file_name)]

    def create_boxes(
        self, half_extents: Sequence[Vec3], positions: Sequence[Vec3], rgba: Floats,
        lateral_friction: float = 0.5,
    ) -> int:
        """A static body made of boxes (positions relative to the world origin); returns its body id."""
        self.version += 1
        c = self.client
        n = len(half_extents)
        col = c.createCollisionShapeArray(
            [pybullet.GEOM_BOX] * n, halfExtents=[list(h) for h in half_extents],
            collisionFramePositions=[list(p) for p in positions],
        )
        vis = c.createVisualShapeArray(
            [pybullet.GEOM_BOX] * n, halfExtents=[list(h) for h in half_extents],
            visualFramePositions=[list(p) for p in positions], rgbaColors=[list(rgba)] * n,
        )
        body = int(c.createMultiBody(0.0, col, vis, [0.0, 0.0, 0.0]))
        c.changeDynamics(body, -1, lateralFriction=lateral_friction)
        return body

    def apply_texture(self, body: int, png: str) -> None:
        """Load a PNG texture and put it on a body's visual shape (white base colour, so the texture shows)."""
        self.version += 1
        tex = self.client.loadTexture(png)
        self.client.changeVisualShape(body, -1, textureUniqueId=tex, rgbaColor=[1.0, 1.0, 1.0, 1.0])
        self._colours.pop(body, None)

    def set_visible(self, body: int, visible: bool) -> None:
        """Show or hide a body in camera images. Hidden shapes (alpha 0) cost TinyRenderer nothing, where parked
        or out-of-view ones still cost ~0.05 ms (an object) to ~2 ms (the arm) a render.
        """
        for link, rgba in self._link_colours(body):
            self.client.changeVisualShape(body, link, rgbaColor=[*rgba[:3], rgba[3] if visible else 0.0])
        if visible:
            self._hidden.discard(body)
        else:
            self._hidden.add(body)

    @property
    def hidden(self) -> frozenset[int]:
        """Bodies hidden with :meth:`set_visible`."""
        return frozenset(self._hidden)

    def _link_colours(self, body: int) -> list[tuple[int, tuple[float, ...]]]:
        if body not in self._colours:
            self._colours[body] = [(int(d[1]), tuple(d[7])) for d in self.client.getVisualShapeData(body)]
        return self._colours[body]

    def set_damping(self, body: int, linear: float, angular: float) -> None:
        """Velocity damping of a body's base (Bullet's default is 0.04 for both)."""
        self.client.changeDynamics(body, -1, linearDamping=linear, angularDamping=angular)

    def set_mass(self, body: int, mass: float) -> None:
        """Change a body's mass; 0 makes it static (parked bodies cost no simulation)."""
        self.client.changeDynamics(body, -1, mass=mass)

    def get_pose(self, body: int) -> tuple[np.ndarray, np.ndarray]:
        """World position (3,) and quaternion (4,) of a body's base."""
        pos, orn = self.client.getBasePositionAndOrientation(body)
        return np.asarray(pos, dtype=np.float64), np.asarray(orn, dtype=np.float64)

    def set_pose(self, body: int, position: Floats, orientation: Floats) -> None:
        """Teleport a body's base and zero its velocity."""
        self.version += 1
        c = self.client
        c.resetBasePositionAndOrientation(body, list(position), list(orientation))
        c.resetBaseVelocity(body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])

    def relative_pose(
        self, frame_pos: Floats, frame_orn: Floats, pos: Floats, orn: Floats,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Express a world pose in a frame given by its world pose."""
        inv_p, inv_q = self.client.invertTransform(list(frame_pos), list(frame_orn))
        p, q = self.client.multiplyTransforms(inv_p, inv_q, list(pos), list(orn))
        return np.asarray(p), np.asarray(q)

    def compose_pose(
        self, frame_pos: Floats, frame_orn: Floats, pos: Floats, orn: Floats,
    ) -> tuple[np.ndarray, np.ndarray]:
        """World pose of a pose given in a frame."""
        p, q = self.client.multiplyTransforms(list(frame_pos), list(frame_orn), list(pos), list(orn))
        return np.asarray(p), np.asarray(q)

    def transform_points(self, pos: Floats, orn: Floats, points: np.ndarray) -> np.ndarray:
        """Map ``(N, 3)`` points from a body frame (given by its world pose) to the world frame."""
        rot = np.asarray(self.client.getMatrixFromQuaternion(list(orn))).reshape(3, 3)
        return points @ rot.T + np.asarray(pos)

    def get_speed(self, body: int) -> tuple[float, float]:
        """Linear (m/s) and angular (rad/s) speed of a body's base."""
        lin, ang = self.client.getBaseVelocity(body)
        return float(np.linalg.norm(lin)), float(np.linalg.norm(ang))

    def get_aabb(self, body: int, link: int = -1) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounding box (min, max) in the world frame."""
        lo, hi = self.client.getAABB(body, link)
        return np.asarray(lo), np.asarray(hi)

    def contact_bodies(self, body: int, link: int | None = None) -> set[int]:
        """Ids of the bodies touching ``body`` (or one of its links)."""
        if link is None:
            pts = self.client.getContactPoints(bodyA=body)
        else:
            pts = self.client.getContactPoints(bodyA=body, linkIndexA=link)
        return {int(p[2]) for p in pts}

    def ray_hits(self, starts: np.ndarray, ends: np.ndarray) -> list[tuple[int, np.ndarray]]:
        """Cast rays (``(N, 3)`` starts and ends, metres); returns (body id or -1, hit point) per ray."""
        results = self.client.rayTestBatch(starts.tolist(), ends.tolist())
        return [(int(r[0]), np.asarray(r[3])) for r in results]

    # ----------------------------------------------------------------------------------------------------------
    # articulated bodies
    def n_joints(self, body: int) -> int:
        """Number of joints of a body."""
        return int(self.client.getNumJoints(body))

    def joint_limits(self, body: int, joint: int) -> tuple[float, float]:
        """Lower and upper limit of a joint."""
        info = self.client.getJointInfo(body, joint)
        return float(info[8]), float(info[9])

    def joint_positions(self, body: int, joints: Sequence[int]) -> np.ndarray:
        """Positions of some joints."""
        return np.array([s[0] for s in self.client.getJointStates(body, list(joints))], dtype=np.float64)

    def reset_joints(self, body: int, joints: Sequence[int], positions: Floats) -> None:
        """Teleport joints (zero velocity) without simulating."""
        self.version += 1
        # One call a joint: resetJointStatesMultiDof leaves the world in another state (seeded rollouts differ).
        reset = self.client.resetJointState
        for j, q in zip(joints, positions, strict=True):
            reset(body, j, float(q), 0.0)

    def position_control(
        self, body: int, joints: Sequence[int], targets: Floats, forces: Floats,
        max_velocity: float | None = None, position_gain: float = 0.3, velocity_gain: float = 1.0,
    ) -> None:
        """Drive joints towards targets with PD position motors (one call for all without ``max_velocity``; one call
        per joint with it: pybullet's array form has no max-velocity argument).
        """
        c = self.client
        if max_velocity is None:
            n = len(joints)
            c.setJointMotorControlArray(
                body, list(joints), pybullet.POSITION_CONTROL, targetPositions=[float(q) for q in targets],
                forces=[float(f) for f in forces], positionGains=[position_gain] * n, velocityGains=[velocity_gain] * n,
            )
            return
        control = c.setJointMotorControl2
        for j, q, f in zip(joints, targets, forces, strict=True):
            control(body, j, pybullet.POSITION_CONTROL, targetPosition=float(q), force=float(f),
                    positionGain=position_gain, velocityGain=velocity_gain, maxVelocity=max_velocity)

    def link_pose(self, body: int, link: int) -> tuple[np.ndarray, np.ndarray]:
        """World position and quaternion of a link's frame."""
        s = self.client.getLinkState(body, link, computeForwardKinematics=True)
        return np.asarray(s[4], dtype=np.float64), np.asarray(s[5], dtype=np.float64)

    def inverse_kinematics(
        self, body: int, link: int, position: Floats, orientation: Floats,
    ) -> np.ndarray:
        """Joint positions (all movable joints) that put ``link``'s frame at the given pose, solved from the
        current joint positions.
        """
        q = self.client.calculateInverseKinematics(body, link, list(position), list(orientation))
        return np.asarray(q, dtype=np.float64)

    # ----------------------------------------------------------------------------------------------------------
    # simulation and state
    def set_solver_iterations(self, n: int | None = None) -> None:
        """Constraint-solver iterations per substep from now on (None: back to ``n_solver_iterations``)."""
        self.client.setPhysicsEngineParameter(numSolverIterations=self.n_solver_iterations if n is None else n)

    def step(self, n: int = 1) -> None:
        """Advance the physics by ``n`` substeps of :data:`TIME_STEP`."""
        step = self.client.stepSimulation
        for _ in range(n):
            step()
        self.substeps += n
        self.version += 1
        if self.step_hook is not None:
            self.step_hook()

    # ----------------------------------------------------------------------------------------------------------
    # cameras
    def view_matrix(self, target: Vec3, distance: float, yaw: float, pitch: float, roll: float = 0.0) -> list[float]:
        """OpenGL view matrix of a camera orbiting ``target`` (angles in degrees)."""
        return list(self.client.computeViewMatrixFromYawPitchRoll(list(target), distance, yaw, pitch, roll, 2))

    def projection_matrix(self, fov: float, aspect: float, near: float, far: float) -> list[float]:
        """OpenGL projection matrix (vertical field of view in degrees)."""
        return list(self.client.computeProjectionMatrixFOV(fov, aspect, near, far))

    def render(
        self, width: int, height: int, view: Floats, projection: Floats, cull: Sequence[int] = (),
        near: float = 0.01, far: float = 10.0,
    ) -> RenderResult:
        """Render RGB and segmentation with the CPU TinyRenderer (deterministic, headless).

        ``cull``: bodies whose links are hidden for this render where their bounding box lies wholly outside the
        camera's view. TinyRenderer transforms every vertex of every visible shape, in view or not (the arm's
        links cost ~2.5 ms of a 3.9 ms 48-pixel render, though only the fingertips are usually in view); a link
        outside the view frustum cannot colour a pixel, so the image is the same (``tests/test_envs.py``).
        ``near`` and ``far``: the clipping planes of ``projection`` (metres), which turn the depth buffer into
        metres.
        """
        culled = [bl for body in cull if body not in self._hidden for bl in self._outside_view(body, view, projection)]
        c = self.client
        for body, link, rgba in culled:
            c.changeVisualShape(body, link, rgbaColor=[*rgba[:3], 0.0])
        try:
            _, _, rgba_img, depth_buffer, seg = c.getCameraImage(
                width, height, list(view), list(projection), renderer=pybullet.ER_TINY_RENDERER, shadow=0,
            )
        finally:
            for body, link, rgba in culled:
                c.changeVisualShape(body, link, rgbaColor=list(rgba))
        rgb = np.asarray(rgba_img, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()
        segmentation = np.asarray(seg, dtype=np.int32).reshape(height, width)
        # Pixels of link k of body b are encoded b + (k+1) << 24; keep the body id.
        segmentation = np.where(segmentation >= 0, segmentation & ((1 << 24) - 1), -1).astype(np.int32)
        # The OpenGL depth buffer holds d in [0, 1], non-linear in distance: z = far * near / (far - (far - near) d).
        d = np.asarray(depth_buffer, dtype=np.float64).reshape(height, width)
        depth = (far * near / (far - (far - near) * d)).astype(np.float32)
        return RenderResult(rgb=rgb, segmentation=segmentation, depth=depth)

    def _outside_view(
        self, body: int, view: Floats, projection: Floats, margin: float = 0.02,
    ) -> list[tuple[int, int, tuple[float, ...]]]:
        """The visible links of ``body`` whose bounding box (grown by ``margin`` metres: it bounds the collision
        shape, the visual mesh may reach a little further) lies wholly outside the view frustum: all eight corners
        beyond one clip plane.
        """
        # OpenGL matrices are column-major.
        clip_from_world = np.asarray(projection, dtype=np.float64).reshape(4, 4).T @ np.asarray(
            view, dtype=np.float64).reshape(4, 4).T
        links = [(link, rgba) for link, rgba in self._link_colours(body) if rgba[3] > 0.0]
        corners = np.empty((len(links), 8, 4))
        for i, (link, _) in enumerate(links):
            lo, hi = self.client.getAABB(body, link)
            lo, hi = np.asarray(lo) - margin, np.asarray(hi) + margin
            corners[i, :, :3] = [[(lo, hi)[a][0], (lo, hi)[b][1], (lo, hi)[c][2]]
                                 for a in (0, 1) for b in (0, 1) for c in (0, 1)]
        corners[:, :, 3] = 1.0
        clip = corners @ clip_from_world.T  # (links, 8, 4)
        xyz, w = clip[..., :3], clip[..., 3:]
        outside: np.ndarray = np.any(np.all(xyz < -w, axis=1) | np.all(xyz > w, axis=1), axis=1)
        return [(body, link, rgba) for (link, rgba), out in zip(links, outside.tolist(), strict=True) if out]
