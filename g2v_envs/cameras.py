"""Camera poses (pure configuration; the simulator adapter turns them into matrices and images)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np


@dataclass(frozen=True)
class CameraConfig:
    """A pinhole camera orbiting a target point.

    Attributes:
        target: look-at point (metres, world frame).
        distance: camera distance from the target (metres).
        yaw: degrees about the vertical.
        pitch: degrees, negative looks down.
        fov: vertical field of view (degrees).
        near: near clipping plane (metres).
        far: far clipping plane (metres).
    """

    target: tuple[float, float, float]
    distance: float
    yaw: float
    pitch: float
    fov: float
    near: float = 0.01
    far: float = 10.0

    def randomized(self, rng: np.random.Generator, amount: float) -> CameraConfig:
        """The anchor's per-episode randomisation: yaw and pitch +-3 deg, fov +-2 deg, times ``amount``."""
        if amount == 0.0:
            return self
        return replace(
            self,
            yaw=self.yaw + amount * rng.uniform(-3, 3),
            pitch=self.pitch + amount * rng.uniform(-3, 3),
            fov=self.fov + amount * rng.uniform(-2, 2),
        )


#: The anchor's over-the-shoulder camera (pybullet_envs KukaDiverseObjectEnv): the tray fills ~60 % of the image
#: width and an object is ~7 px across at 64 px.
ANCHOR_SCENE_CAMERA = CameraConfig(target=(0.23, 0.2, 0.54), distance=1.0, yaw=245.0, pitch=-56.0, fov=20.0)
#: The default scene camera: it looks across the tray from the side opposite the robot, framed so that the tray's
#: interior (and 6 cm above its floor) fills the image even at the largest jitter; objects get ~2x the anchor's
#: pixels at the same rendering and training cost.
TRAY_SCENE_CAMERA = CameraConfig(target=(0.60, 0.02, -0.16), distance=1.22, yaw=180.0, pitch=-65.0, fov=20.0)
#: Scene cameras by name (the envs' and the collector's ``scene_camera`` argument).
SCENE_CAMERAS = {"tray": TRAY_SCENE_CAMERA, "anchor": ANCHOR_SCENE_CAMERA}
SCENE_CAMERA = TRAY_SCENE_CAMERA
#: The camera the arm presents a grasped object to: it looks slightly upwards at the gripper, so that nothing of
#: the bin is behind the object.
OUTCOME_CAMERA = CameraConfig(target=(0.35, -0.42, 0.02), distance=0.35, yaw=180.0, pitch=10.0, fov=36.0)


@dataclass(frozen=True, eq=False)
class CameraCalibration:
    """A rendered camera's intrinsics and extrinsics, and the maps between its pixels and world points.

    Conventions: pixel ``(row, col)`` indexes an ``(H, W)`` image, row 0 at the top; its centre is at image
    coordinates ``(u, v) = (col, row)``. :attr:`intrinsics` and :attr:`camera_from_world` follow OpenCV (x right,
    y down, z forward along the optical axis); depth is the distance along that axis (metres), as the envs'
    ``scene_depth`` holds it. World points are metres in the simulation's world frame (z up).

    Example:
        >>> import numpy as np
        >>> cal = CameraCalibration(np.array([[100.0, 0, 31.5], [0, 100.0, 31.5], [0, 0, 1]]), np.eye(4), 64, 64)
        >>> point = cal.pixels_to_points(np.array([[31.5, 41.5]]), np.array([2.0]))
        >>> point.round(3).tolist(), cal.points_to_pixels(point).round(3).tolist()
        ([[0.2, 0.0, 2.0]], [[31.5, 41.5]])

    Attributes:
        intrinsics: ``(3, 3)`` K: ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` in pixels.
        camera_from_world: ``(4, 4)`` rigid transform of world points into the camera frame (the extrinsics).
        width: image width (pixels).
        height: image height (pixels).
    """

    intrinsics: np.ndarray
    camera_from_world: np.ndarray
    width: int
    height: int

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, CameraCalibration):
            return NotImplemented
        return (self.width, self.height) == (other.width, other.height) and bool(
            np.array_equal(self.intrinsics, other.intrinsics)
            and np.array_equal(self.camera_from_world, other.camera_from_world))

    __hash__ = None  # type: ignore[assignment]

    @classmethod
    def from_opengl(cls, view: list[float] | np.ndarray, projection: list[float] | np.ndarray, width: int,
                    height: int) -> CameraCalibration:
        """From the column-major OpenGL view and projection matrices a renderer draws with.

        OpenGL's eye frame looks along -z with y up; OpenCV's flips y and z. A symmetric frustum maps the image
        edge (not the edge pixel's centre) to NDC +-1, so ``fx = P[0, 0] W / 2`` and ``cx = (W - 1) / 2``.
        """
        eye_from_world = np.asarray(view, dtype=np.float64).reshape(4, 4).T
        proj = np.asarray(projection, dtype=np.float64).reshape(4, 4).T
        if abs(proj[0, 2]) > 1e-9 or abs(proj[1, 2]) > 1e-9:
            raise ValueError("an off-centre projection: expected a symmetric frustum (PyBullet's FOV projection)")
        k = np.array([[proj[0, 0] * width / 2.0, 0.0, (width - 1) / 2.0],
                      [0.0, proj[1, 1] * height / 2.0, (height - 1) / 2.0],
                      [0.0, 0.0, 1.0]])
        return cls(k, np.diag([1.0, -1.0, -1.0, 1.0]) @ eye_from_world, int(width), int(height))

    @property
    def world_from_camera(self) -> np.ndarray:
        """``(4, 4)`` the inverse of :attr:`camera_from_world`: the camera's pose in the world."""
        return np.linalg.inv(self.camera_from_world)

    @property
    def position(self) -> np.ndarray:
        """``(3,)`` the camera's centre in the world (metres)."""
        return self.world_from_camera[:3, 3]

    def pixels_to_points(self, pixels: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """World points seen at ``pixels`` at ``depth``.

        Args:
            pixels: ``(N, 2)`` (row, col), integer or sub-pixel.
            depth: ``(N,)`` metres along the optical axis (e.g. ``scene_depth[row, col]``).

        Returns:
            ``(N, 3)`` world points (metres).
        """
        pixels = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        z = np.asarray(depth, dtype=np.float64).reshape(-1)
        if len(z) != len(pixels):
            raise ValueError(f"{len(pixels)} pixels and {len(z)} depths: expected one depth a pixel")
        (fx, _, cx), (_, fy, cy) = self.intrinsics[0], self.intrinsics[1]
        cam = np.stack([(pixels[:, 1] - cx) / fx * z, (pixels[:, 0] - cy) / fy * z, z, np.ones_like(z)], axis=1)
        return (cam @ self.world_from_camera.T)[:, :3]

    def points_to_pixels(self, points: np.ndarray) -> np.ndarray:
        """``(N, 2)`` sub-pixel (row, col) where world ``points`` ``(N, 3)`` appear (in front of the camera)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        cam = np.concatenate([p, np.ones((len(p), 1))], axis=1) @ self.camera_from_world.T
        uv = cam[:, :3] @ self.intrinsics.T
        return np.stack([uv[:, 1] / uv[:, 2], uv[:, 0] / uv[:, 2]], axis=1)

    def depth_to_points(self, depth: np.ndarray) -> np.ndarray:
        """``(H, W, 3)`` world point of every pixel of a ``(H, W)`` depth image."""
        depth = np.asarray(depth)
        if depth.shape != (self.height, self.width):
            raise ValueError(f"a depth image of shape {depth.shape}: expected ({self.height}, {self.width})")
        rows, cols = np.indices(depth.shape)
        pixels = np.stack([rows.ravel(), cols.ravel()], axis=1)
        return self.pixels_to_points(pixels, depth.ravel()).reshape(self.height, self.width, 3)
