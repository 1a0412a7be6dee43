"""``QTOpt.pretrained``: the shipped closed-loop policy loads in one line, acts through ``predict(obs,
deterministic=True)`` as any SB3 model (the same action for the same observation, whole episodes replayed exactly),
beats the random policy on the closed-loop ceiling's held-out bins (as ``examples/closed_loop_policy.py`` shows it),
and refuses what it cannot read."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from g2v_sb3.qtopt import QTOpt
from g2v_sb3.qtopt.shipped import PRETRAINED

ROOT = Path(__file__).resolve().parents[1]
#: The closed-loop ceiling's held-out bins: episode t of a split is bin SEEDS[split] + t (its random policy's
#: outcomes on them are committed in benchmarks/results/closed_loop_ceiling.json).
SEEDS = {"train": 30_000, "test": 40_000}


def _episode(model: QTOpt, env, seed: int) -> tuple[list[np.ndarray], float]:
    obs, _ = env.reset(seed=seed)
    actions, done, reward = [], False, 0.0
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        actions.append(action)
        obs, reward, terminated, truncated, _ = env.step(action)
        done = terminated or truncated
    return actions, float(reward)


@pytest.fixture(scope="module")
def shipped() -> tuple[QTOpt, object]:
    model = QTOpt.pretrained("bin-continuous")
    env = QTOpt.pretrained_env("bin-continuous")
    yield model, env
    env.close()


def test_the_shipped_policy_acts_deterministically_in_its_env(shipped) -> None:
    model, env = shipped
    assert env.unwrapped.spec.id == PRETRAINED["bin-continuous"].env_id == "g2v/KukaBinGrasp-v0"
    # SB3 reads the env's channel-last scenes channel first, as it does for any image env.
    assert env.observation_space.shape == (32, 32, 3) and model.observation_space.shape == (3, 32, 32)
    assert model.action_space == env.action_space
    obs, _ = env.reset(seed=SEEDS["train"])
    first, _ = model.predict(obs, deterministic=True)
    again, _ = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(first, again)
    assert env.action_space.contains(first)
    a, ra = _episode(model, env, SEEDS["train"] + 1)
    b, rb = _episode(model, env, SEEDS["train"] + 1)
    assert ra == rb and len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def test_the_shipped_policy_beats_random_on_the_held_out_bins(shipped) -> None:
    model, env = shipped
    n = 30
    wins = [_episode(model, env, SEEDS["train"] + t)[1] > 0 for t in range(n)]
    ceiling = json.loads((ROOT / "benchmarks" / "results" / "closed_loop_ceiling.json").read_text())["results"]
    random = next(r["outcomes"][:n] for r in ceiling if (r["cell"]["env"], r["cell"]["control"], r["cell"]["variant"],
                                                          r["cell"]["controller"], r["cell"]["split"])
                  == ("bin", "continuous", "default", "random", "train"))
    assert sum(wins) >= sum(random) + 3, (sum(wins), sum(random))
    # The example acts the same way (its own env, the same bins).
    sys.path.insert(0, str(ROOT / "examples"))
    import closed_loop_policy

    rates = closed_loop_policy.main(closed_loop_policy.Args(episodes=n, split="train", seed=SEEDS["train"]))
    assert rates["qtopt"] == sum(wins) / n


def test_pretrained_refuses_unknown_names_and_envs_it_cannot_read() -> None:
    with pytest.raises(ValueError, match="'bin-pose': expected one of"):
        QTOpt.pretrained("bin-pose")
    env = QTOpt.pretrained_env("bin-continuous", image_size=64)
    with pytest.raises(ValueError, match=r"\(64, 64, 3\).*reads Box\(0, 255, \(3, 32, 32\)"):
        QTOpt.pretrained("bin-continuous", env=env)
    env.close()
    with QTOpt.pretrained_env("bin-continuous") as env:  # its own env attaches, to go on training
        assert QTOpt.pretrained("bin-continuous", env=env).get_env() is not None
