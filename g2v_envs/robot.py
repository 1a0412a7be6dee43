"""The KUKA iiwa with its two-finger (WSG50-style) gripper, driven through the simulator adapter.

The arm is addressed by its end-effector target: a position (metres, world frame) of link 6 and a vertical yaw
(radians) of the gripper. Two ways of moving it:

- :meth:`Kuka.teleport` sets the joints from inverse kinematics without simulating: used for free-space motion,
  where nothing can be touched and physics would only spend time;
- :meth:`Kuka.move` runs physics substeps with the anchor's position motors: used wherever contact matters
  (descending into the bin, closing, lifting).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from g2v_envs.sim import Simulator

_ARM_JOINTS = (0, 1, 2, 3, 4, 5, 6)
_WRIST_JOINT = 7
_LEFT_FINGER, _LEFT_TIP = 8, 10
_RIGHT_FINGER, _RIGHT_TIP = 11, 13
_END_EFFECTOR_LINK = 6
_GRIPPER_LINK = 7
# Movable joints as calculateInverseKinematics orders them (9 and 12 are fixed).
_MOVABLE = (0, 1, 2, 3, 4, 5, 6, 7, 8, 10, 11, 13)
# The anchor's initial arm joints (pybullet_envs kuka.py): an elbow-up pose that seeds IK into the right branch.
# (The anchor's null-space lists have 7 entries for 12 degrees of freedom, so pybullet ignored them; so do we.)
_HOME = (0.006418, 0.413184, -0.011401, -1.589317, 0.005379, 1.137684, -0.006539)
#: The gripper points straight down (Euler (0, -pi, 0)).
_DOWN = (0.0, 1.0, 0.0, 6.123e-17)

BASE_POSITION = (-0.1, 0.0, 0.07)
#: Finger angle of an open gripper (the anchor's 0.3) and of a closed one.
OPEN, CLOSED = 0.3, 0.0
#: Fingertip height below the end-effector link (metres), measured on the model with the gripper pointing down.
FINGERTIP_DROP = 0.262


@dataclass(frozen=True)
class MotorConfig:
    """Motor settings of the anchor (pybullet_envs kuka.py); raising ``max_velocity`` broke grasping."""

    arm_force: float = 200.0
    max_velocity: float = 0.35
    left_finger_force: float = 2.0
    right_finger_force: float = 2.5
    tip_force: float = 2.0
    #: Inverse kinematics is solved once every this many substeps (every substep bought nothing measurable).
    ik_every: int = 10


class Kuka:
    """The arm and gripper of one env.

    Args:
        sim: the env's simulator.
        motors: motor settings.
    """

    def __init__(self, sim: Simulator, motors: MotorConfig | None = None) -> None:
        self.sim = sim
        self.motors = motors or MotorConfig()
        self.body = sim.load_sdf("kuka_iiwa/kuka_with_gripper2.sdf")[0]
        sim.set_pose(self.body, BASE_POSITION, (0.0, 0.0, 0.0, 1.0))
        self.gripper_links = tuple(range(_GRIPPER_LINK, _RIGHT_TIP + 1))
        self.target_position = np.zeros(3)
        self.target_yaw = 0.0
        self.finger_angle = OPEN

    # ------------------------------------------------------------------------------------------------------
    def _ik(self, position: np.ndarray) -> np.ndarray:
        q = self.sim.inverse_kinematics(self.body, _END_EFFECTOR_LINK, position, _DOWN)
        return q[: len(_ARM_JOINTS)]

    def _fingers(self, angle: float) -> tuple[list[int], list[float]]:
        return [_LEFT_FINGER, _RIGHT_FINGER, _LEFT_TIP, _RIGHT_TIP], [-angle, angle, 0.0, 0.0]

    def teleport(self, position: np.ndarray, yaw: float, finger_angle: float | None = OPEN) -> None:
        """Put the end effector at ``position`` with gripper ``yaw`` without simulating, and hold it there.

        ``finger_angle=None`` leaves the fingers as they are (holding whatever they hold).
        """
        position = np.asarray(position, dtype=np.float64)
        # IK is iterative and starts from the current joints: solving from the home pose every time makes a
        # teleport a function of its target alone (reproducible), and two refinements bring it within ~0.1 mm.
        self.sim.reset_joints(self.body, _ARM_JOINTS, _HOME)
        for _ in range(3):
            q = self._ik(position)
            self.sim.reset_joints(self.body, _ARM_JOINTS, q)
        self.sim.reset_joints(self.body, [_WRIST_JOINT], [yaw])
        if finger_angle is not None:
            joints, angles = self._fingers(finger_angle)
            self.sim.reset_joints(self.body, joints, angles)
            self.finger_angle = finger_angle
        self.target_position, self.target_yaw = position.copy(), float(yaw)
        self._hold(q)

    def _hold(self, q: np.ndarray) -> None:
        m = self.motors
        self.sim.position_control(
            self.body, _ARM_JOINTS, q, [m.arm_force] * len(_ARM_JOINTS), max_velocity=m.max_velocity,
        )
        self._command_wrist_and_fingers()

    def _command_wrist_and_fingers(self) -> None:
        m = self.motors
        joints, angles = self._fingers(self.finger_angle)
        self.sim.position_control(
            self.body, [_WRIST_JOINT, *joints], [self.target_yaw, *angles],
            [m.arm_force, m.left_finger_force, m.right_finger_force, m.tip_force, m.tip_force],
        )

    def move(
        self, position: np.ndarray, yaw: float, n_substeps: int, finger_angle: float | None = None,
        close_over: int = 0, until: Callable[[], bool] | None = None,
    ) -> bool:
        """Drive to the target with physics for ``n_substeps``; optionally ramp the fingers to ``finger_angle``
        over the first ``close_over`` substeps, and move the target linearly from where it was.

        ``until`` is checked after every inverse-kinematics period (``motors.ik_every`` substeps): once it returns
        true the motion stops there, with the target where it had got to. Returns whether it stopped early.
        """
        start = self.target_position.copy()
        goal = np.asarray(position, dtype=np.float64)
        start_angle = self.finger_angle
        end_angle = start_angle if finger_angle is None else finger_angle
        self.target_yaw = float(yaw)
        every = self.motors.ik_every
        for k in range(0, n_substeps, every):
            frac = min(1.0, (k + every) / n_substeps)
            self.target_position = start + frac * (goal - start)
            if close_over > 0:
                self.finger_angle = start_angle + min(1.0, (k + every) / close_over) * (end_angle - start_angle)
            else:
                self.finger_angle = end_angle
            self._hold(self._ik(self.target_position))
            self.sim.step(min(every, n_substeps - k))
            if until is not None and until():
                return True
        self.target_position = goal
        return False

    # ------------------------------------------------------------------------------------------------------
    def end_effector_position(self) -> np.ndarray:
        """Actual world position of link 6 (metres)."""
        return self.sim.link_pose(self.body, _END_EFFECTOR_LINK)[0]

    def gripper_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World pose of the gripper base link."""
        return self.sim.link_pose(self.body, _GRIPPER_LINK)

    def finger_opening(self) -> float:
        """How far apart the two fingers stand, as the sum of their joint angles (rad): the gripper's own sense of
        whether something is between its fingers.
        """
        left, right = self.sim.joint_positions(self.body, [_LEFT_FINGER, _RIGHT_FINGER])
        return float(right - left)

    def touching(self) -> set[int]:
        """Bodies in contact with any gripper link (used to carry a held body through a teleport)."""
        found: set[int] = set()
        for link in self.gripper_links:
            found |= self.sim.contact_bodies(self.body, link)
        found.discard(self.body)
        return found
