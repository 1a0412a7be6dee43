"""The named QT-Opt policies in the package (:meth:`~g2v_sb3.qtopt.QTOpt.pretrained`), each with the env it acts in.

``bin-continuous``: indiscriminate closed-loop grasping on ``g2v/KukaBinGrasp-v0`` with ``control="continuous"``
(the default automatic descent) at ``image_size=32``: QT-Opt trained online from RGB alone, 6,000 offline episodes
(half by a scripted steering controller) in its replay buffer first, then 30,000 env steps of its own
(``benchmarks/studies/closed_loop_online.py``; the snapshot chosen on seen tuning bins). Its figures (held-out bins,
300 a split, against random on the same bins) are in ``docs/learning.md`` and the README.

A policy file is an SB3 model zip (``QTOpt.load`` reads it as well; :func:`write_policy_file` makes one), saved
without replay buffer and with a fresh optimizer, its second critic and both targets copies of the first (acting
reads the first alone; 286 KB): ``model.learn`` goes on from it as from a new run's weights.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from g2v_sb3.weights import PACKAGE_DIR


@dataclass(frozen=True)
class ShippedPolicy:
    """A named policy: its file in the package, the env id and the ``gym.make`` keywords it was trained in."""

    file: str
    env_id: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)

    @property
    def path(self) -> Path:
        """The policy file."""
        return PACKAGE_DIR / self.file


#: The named policies.
PRETRAINED: dict[str, ShippedPolicy] = {
    "bin-continuous": ShippedPolicy("qtopt_bin_continuous.zip", "g2v/KukaBinGrasp-v0",
                                    {"control": "continuous", "image_size": 32}),
}


def shipped(name: str) -> ShippedPolicy:
    """The named policy's record.

    Raises:
        ValueError: ``name`` is not a shipped policy.
        FileNotFoundError: its file is missing from the package.
    """
    if name not in PRETRAINED:
        raise ValueError(f"QT-Opt policy {name!r}: expected one of {sorted(PRETRAINED)}")
    record = PRETRAINED[name]
    if not record.path.is_file():
        raise FileNotFoundError(f"QT-Opt policy {name!r}: {record.path} is missing from the package (a broken "
                                "install?)")
    return record


def write_policy_file(model: Any, path: Path) -> Path:
    """Write a trained QT-Opt ``model`` as a policy file for the package: an SB3 zip without replay
    buffer, TensorBoard folder or optimizer moments (a fresh optimizer of the same settings), so it is ~half the
    size of a checkpoint's and names no path of this machine; Q2 and the targets become copies of Q1 (the greedy
    policy reads Q1 alone), stored once.
    """
    policy = model.policy
    params = [p for group in policy.optimizer.param_groups for p in group["params"]]
    policy.optimizer = policy.optimizer_class(params, lr=model.lr_schedule(1), **policy.optimizer_kwargs)
    model.tensorboard_log = None
    model.replay_buffer = None
    from stable_baselines3.her.her_replay_buffer import HerReplayBuffer

    if isinstance(model.replay_buffer_class, type) and issubclass(model.replay_buffer_class, HerReplayBuffer):
        from stable_baselines3.common.buffers import DictReplayBuffer  # a relabeling buffer needs an env to load

        model.replay_buffer_class, model.replay_buffer_kwargs = DictReplayBuffer, {}
    for net in (policy.q_net2, policy.q_net1_target, policy.q_net2_target):  # acting reads Q1 alone
        net.load_state_dict(policy.q_net1.state_dict())
    path.parent.mkdir(parents=True, exist_ok=True)
    model.save(path)
    _share_critics(path)
    return path


def _share_critics(path: Path) -> None:
    """Rewrite the zip's ``policy.pth`` so the four equal critics share one storage (torch stores it once)."""
    import io
    import zipfile

    with zipfile.ZipFile(path) as z:
        files = {n: z.read(n) for n in z.namelist()}
    state = torch.load(io.BytesIO(files["policy.pth"]), map_location="cpu")
    for key in list(state):
        for prefix in ("q_net2.", "q_net1_target.", "q_net2_target."):
            if key.startswith(prefix):
                state[key] = state["q_net1." + key[len(prefix):]]
    buffer = io.BytesIO()
    torch.save(state, buffer)
    files["policy.pth"] = buffer.getvalue()
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in files.items():
            z.writestr(name, data)


__all__ = ["PRETRAINED", "ShippedPolicy", "shipped", "write_policy_file"]
