"""The learner's bfloat16 arithmetic and the refit's threads (``LoopConfig.precision``, ``refit_threads``)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from g2v_sb3.instance.algorithm1 import LoopConfig
from g2v_sb3.instance.algorithm1.learner import Learner
from g2v_sb3.reward.labels import LabelScheme


class PlantedStore:
    """Grasps whose label is 1 exactly where the goal's vector is planted in the scene map's cell under the grasp:
    what the critic's heatmap term can learn in a few hundred steps (the goal embedding is the goal input).
    """

    def __init__(self, n: int = 256, seed: int = 0) -> None:
        rng = np.random.default_rng(seed)
        goals = rng.normal(size=(n, 128)).astype(np.float32)
        goals /= np.linalg.norm(goals, axis=1, keepdims=True)
        scenes = rng.normal(scale=0.3, size=(n, 128, 16, 16)).astype(np.float32)
        cells = rng.integers(0, 16, (n, 2))
        labels = rng.random(n) < 0.5
        for i, (r, c) in enumerate(cells):
            if labels[i]:
                scenes[i, :, r, c] += 3.0 * goals[i]
        # the action's (x, y) in [-1, 1] points at the cell's centre (x: column, y: row)
        xy = (cells[:, ::-1] + 0.5) / 8.0 - 1.0
        actions = np.concatenate([xy, np.zeros((n, 1))], axis=1).astype(np.float32)
        self._flat = (scenes.astype(np.float16), actions, np.zeros((n, 64, 64, 3), np.uint8), goals,
                      np.arange(n), np.arange(n), labels.astype(np.float32))

    def flat(self) -> tuple[np.ndarray, ...]:
        return self._flat


def _learner(precision: str, **settings: object) -> Learner:
    config = LoopConfig(conditioning="embedding", labels=LabelScheme(pl=True, es=True), precision=precision,
                        **settings)  # type: ignore[arg-type]
    return Learner(config, None)  # type: ignore[arg-type] - step() reads no grasp2vec model


def test_bfloat16_steps_track_float32_and_learn_the_planted_goal() -> None:
    store = PlantedStore()
    a, b = _learner("float32", batch_size=16), _learner("bfloat16", batch_size=16)
    b.critic.load_state_dict(a.critic.state_dict())
    # the same weights and minibatch: the first loss agrees to bfloat16's precision, and is not float32's exactly
    la, lb = a.step(store), b.step(store)  # type: ignore[arg-type]
    assert la == pytest.approx(lb, abs=0.02) and la != lb
    for _ in range(400):
        b.step(store)  # type: ignore[arg-type]
    scenes, actions, _, goals, _, _, labels = store.flat()
    with torch.no_grad():
        logits = b.critic(torch.from_numpy(scenes.astype(np.float32)), torch.from_numpy(actions),
                          torch.from_numpy(goals))
    accuracy = float(((logits > 0).numpy() == (labels > 0.5)).mean())
    assert accuracy > 0.9, accuracy  # chance: 0.5
    assert all(p.dtype == torch.float32 for p in b.critic.parameters())  # the weights stay float32


def test_the_refit_runs_on_its_threads_and_restores_the_callers() -> None:
    seen: list[int] = []

    class Counting(Learner):
        def step(self, store):  # type: ignore[no-untyped-def, override]
            seen.append(torch.get_num_threads())
            return 0.0

    before = torch.get_num_threads()
    config = LoopConfig(conditioning="embedding", labels=LabelScheme(pl=True, es=True), refit_steps=3,
                        refit_threads=2)
    torch.set_num_threads(1)
    try:
        Counting(config, None).refit(PlantedStore(n=8))  # type: ignore[arg-type]
        assert seen == [2, 2, 2] and torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)


@pytest.mark.parametrize(("settings", "match"), [({"precision": "float16"}, "precision='float16'"),
                                                 ({"refit_threads": 0}, "refit_threads")])
def test_bad_learner_settings_are_refused(settings: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        LoopConfig(**settings)
