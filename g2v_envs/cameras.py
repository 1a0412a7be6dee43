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
