"""benchmarks/studies/closed_loop_offline.py: closed-loop episodes into chunk files (resumable, images once) and the
transitions read back from them, checked against the env's own episodes replayed by hand."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

import g2v_envs  # noqa: F401  (registers the ids)
from benchmarks.studies import closed_loop_offline as clo


def test_chunks_hold_each_image_once_and_transitions_index_them(tmp_path: Path) -> None:
    out = tmp_path / "episodes"
    args = clo.parse(["collect", "--episodes", "6", "--chunk", "3", "--workers", "1", "--scripted", "0.5",
                      "--image-size", "32", "--out", str(out)])
    clo.collect(args)
    files = sorted(out.glob("chunk_*.npz"))
    assert [f.name for f in files] == ["chunk_0000000.npz", "chunk_0000003.npz"]
    first = np.load(files[0])
    steps = first["step"]
    n_episodes = int((steps == 0).sum())
    assert n_episodes == 3 and len(first["frames"]) == len(steps) + n_episodes  # m + 1 images an episode of m steps
    # The first episode replayed by hand: the same seed and actions give the same images and reward.
    assert first["frames"].shape[1:] == (32, 32, 3)  # at the size asked for
    env = gym.make(clo.ENV_ID, **clo.env_kwargs("default", image_size=32))
    obs, _ = env.reset(seed=clo.COLLECT_SEED + 0)
    assert np.array_equal(obs, first["frames"][0])
    m = int(np.flatnonzero(steps == 0)[1])
    for t in range(m):
        obs, reward, terminated, truncated, _ = env.step(first["actions"][t])
        assert np.array_equal(obs, first["frames"][t + 1])
    assert terminated and reward == first["rewards"][m - 1]
    env.close()
    # The gripper state stored beside each image is what a gripper_state=True env observes on the same episode.
    env = gym.make(clo.ENV_ID, gripper_state=True, **clo.env_kwargs("default", image_size=32))
    obs, _ = env.reset(seed=clo.COLLECT_SEED + 0)
    for t in range(m + 1):
        assert np.array_equal(obs["observation"], first["frames"][t])
        np.testing.assert_array_equal(obs["gripper"], first["gripper"][t])
        if t < m:
            obs, *_ = env.step(first["actions"][t])
    assert first["gripper"][m, 1] == 1.0 and (first["gripper"][:m, 1] == 0.0).all()  # closed after the grasp only
    env.close()
    # 4 episodes: the first chunk whole and one episode of the second.
    data = clo.load_transitions(str(out), 4)
    assert len(data["kinds"]) == 4 and data["dones"].sum() == 4
    assert np.array_equal(data["obs"][:m], np.arange(m)) and np.array_equal(data["next"][:m], np.arange(1, m + 1))
    assert data["obs"][m] == m + 1  # the second episode starts after the first's last (post-grasp) image
    for k in range(len(data["obs"])):  # every transition's images are consecutive frames of one episode
        assert data["next"][k] == data["obs"][k] + 1 < len(data["frames"])
    with_state = clo.load_transitions(str(out), 4, gripper=True)
    assert with_state["gripper"].shape == (len(with_state["frames"]), 2)
    np.testing.assert_array_equal(with_state["gripper"][: m + 1], first["gripper"][: m + 1])
    # The buffer gets Dict observations whose state is the frame's own.
    fit_args = clo.parse(["fit", "--data", str(out), "--episodes", "4", "--gripper-state"])
    env = gym.make(clo.ENV_ID, gripper_state=True, **clo.env_kwargs("default", image_size=32))
    model = clo.make_model(env, len(with_state["obs"]), fit_args)
    clo.fill(model, with_state)
    buf = model.replay_buffer
    assert buf.size() == len(with_state["obs"]) and model.policy.state_dim == 2
    state = with_state["gripper"]
    np.testing.assert_array_equal(buf.observations["gripper"][1, 0], state[with_state["obs"][1]])
    np.testing.assert_array_equal(buf.next_observations["gripper"][1, 0], state[with_state["obs"][1] + 1])
    env.close()
    # A rerun skips the chunks written; a half-written chunk (killed mid-write) is never read.
    (out / "chunk_0000006.tmp.npz").write_bytes(b"partial")
    mtimes = {f: f.stat().st_mtime for f in files}
    clo.collect(args)
    assert {f: f.stat().st_mtime for f in files} == mtimes
    assert len(clo.load_transitions(str(out), 6)["kinds"]) == 6

