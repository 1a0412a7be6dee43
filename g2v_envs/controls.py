"""Action spaces of the three control modes, and the checks and decoding of actions.

- ``"continuous"``: Cartesian displacement, vertical rotation and (without automatic descent) a close command, all
  in [-1, 1]: ``(dx, dy, dyaw)`` with automatic descent, ``(dx, dy, dz, dyaw, close)`` without.
- ``"discrete"``: the anchor's ``Discrete(7)`` [noop, -x, +x, -y, +y, -yaw, +yaw] with automatic descent, and
  ``Discrete(10)`` [noop, -x, +x, -y, +y, -z, +z, -yaw, +yaw, close] without.
- ``"pose"``: one step, a top-down grasp at ``(x, y, yaw)`` in [-1, 1] scaled to the workspace and [-pi/2, pi/2].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

CONTROLS = ("continuous", "discrete", "pose")


@dataclass(frozen=True)
class Command:
    """A decoded action: a displacement of the end-effector target (metres, world frame), a yaw change (rad), and
    whether to close the gripper (attempt a grasp).
    """

    delta: np.ndarray
    delta_yaw: float
    close: bool


_DISCRETE_AUTO = [(0, 0, 0, 0), (-1, 0, 0, 0), (1, 0, 0, 0), (0, -1, 0, 0), (0, 1, 0, 0), (0, 0, 0, -1), (0, 0, 0, 1)]
_DISCRETE_FREE = [*_DISCRETE_AUTO[:5], (0, 0, -1, 0), (0, 0, 1, 0), (0, 0, 0, -1), (0, 0, 0, 1)]


def action_space(control: str, auto_descend: bool) -> spaces.Space:
    """The action space of a control mode."""
    if control == "continuous":
        return spaces.Box(-1.0, 1.0, shape=(3 if auto_descend else 5,), dtype=np.float32)
    if control == "discrete":
        return spaces.Discrete(len(_DISCRETE_AUTO) if auto_descend else len(_DISCRETE_FREE) + 1)
    if control == "pose":
        return spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
    raise ValueError(f"control={control!r}: expected one of {CONTROLS}")


def check_action(action: object, space: spaces.Space, control: str) -> np.ndarray | int:
    """Validate an action against its space; returns it as a float64 array or an int.

    Raises:
        ValueError: naming the value and what was expected (shape, finiteness, range, integer index).
    """
    if isinstance(space, spaces.Discrete):
        arr = np.asarray(action)
        if arr.shape not in ((), (1,)) or not np.issubdtype(arr.dtype, np.integer):
            raise ValueError(f"action={action!r}: expected one integer in [0, {space.n}) for control={control!r}")
        index = int(arr.reshape(()))
        if not 0 <= index < space.n:
            raise ValueError(f"action={index}: expected an integer in [0, {space.n}) for control={control!r}")
        return index
    assert isinstance(space, spaces.Box)  # noqa: S101 - internal invariant, not user input
    try:
        arr = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"action={action!r}: expected an array of shape {space.shape}") from err
    if arr.shape != space.shape:
        raise ValueError(f"action of shape {arr.shape}: expected shape {space.shape} for control={control!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"action={arr.tolist()}: expected finite values (no NaN or inf)")
    if np.any(arr < -1.0 - 1e-6) or np.any(arr > 1.0 + 1e-6):
        raise ValueError(f"action={arr.tolist()}: expected every value in [-1, 1]")
    return np.clip(arr, -1.0, 1.0)


def decode(action: np.ndarray | int, control: str, auto_descend: bool, dv: float, d_yaw: float) -> Command:
    """Turn a checked closed-loop action into a :class:`Command` (``dv`` metres and ``d_yaw`` radians per unit)."""
    if control == "discrete":
        assert isinstance(action, int)  # noqa: S101 - checked by check_action
        table = _DISCRETE_AUTO if auto_descend else _DISCRETE_FREE
        if not auto_descend and action == len(table):
            return Command(np.zeros(3), 0.0, close=True)
        dx, dy, dz, da = table[action]
        dz = -1 if auto_descend else dz
        return Command(dv * np.array([dx, dy, dz], dtype=np.float64), d_yaw * da, close=False)
    assert isinstance(action, np.ndarray)  # noqa: S101 - checked by check_action
    if auto_descend:
        return Command(dv * np.array([action[0], action[1], -1.0]), d_yaw * float(action[2]), close=False)
    return Command(dv * action[:3].copy(), d_yaw * float(action[3]), close=bool(action[4] > 0.0))
