"""GoalRelabelingReplayBuffer: relabeled rewards against hand-computed values per scheme (PL, ES, Aux, Aux(0),
oracle), episode boundaries, truncation, seeding, deduplicated storage, and stock SB3 DQN/SAC learning with it."""

from __future__ import annotations

import pickle
from collections import Counter

import numpy as np
import pytest
import torch
from gymnasium import spaces
from stable_baselines3 import DQN, SAC
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.her.her_replay_buffer import HerReplayBuffer

from g2v_sb3.reward.relabel import GoalRelabelingReplayBuffer, Label, replay_buffer_nbytes
from tests.goal_toy_env import (
    BLUE,
    EMPTY,
    GREEN,
    RED,
    YELLOW,
    ColourGraspEnv,
    QuadrantColourEmbedder,
    cos,
    image,
    outcome,
)

torch.set_num_threads(1)
SIZE = 4
ID = {RED: 0, GREEN: 1, YELLOW: 2, BLUE: 3}
BOX = spaces.Box(0, 255, (SIZE, SIZE, 3), np.uint8)
SPACE = spaces.Dict({"observation": BOX, "desired_goal": BOX, "achieved_goal": BOX})


def make_buffer(size: int = 64, n_envs: int = 1, space: spaces.Dict = SPACE, **kwargs) -> GoalRelabelingReplayBuffer:
    kwargs.setdefault("model", QuadrantColourEmbedder())
    kwargs.setdefault("seed", 0)
    return GoalRelabelingReplayBuffer(size, space, spaces.Discrete(5), env=None, device="cpu", n_envs=n_envs,
                                      **kwargs)


def scene(level: int) -> np.ndarray:
    return np.full((SIZE, SIZE, 3), level, np.uint8)


Colour = tuple[int, int, int]


def add_episode(buf: GoalRelabelingReplayBuffer, goal: Colour, grasped: Colour | None, n_steps: int = 1,
                truncated: bool = False, scene0: int = 0) -> None:
    """One env's episode: ``n_steps - 1`` waits, then a grasp that holds ``grasped`` (None: a miss) or, with
    ``truncated``, a last wait cut by the time limit."""
    for t in range(n_steps):
        last = t == n_steps - 1
        held = last and not truncated and grasped is not None
        next_achieved = outcome(grasped, SIZE) if held and grasped is not None else image(EMPTY, SIZE)
        obs = {"observation": scene(scene0 + t), "desired_goal": image(goal, SIZE), "achieved_goal": image(EMPTY, SIZE)}
        next_obs = {"observation": scene(scene0 + t + 1), "desired_goal": image(goal, SIZE),
                    "achieved_goal": next_achieved}
        info = {"grasp_success": held, "is_success": held and grasped == goal, "goal_object": ID[goal],
                "grasped_object": ID[grasped] if held and grasped is not None else -1}
        if last and truncated:
            info["TimeLimit.truncated"] = True
        buf.add({k: v[None] for k, v in obs.items()}, {k: v[None] for k, v in next_obs.items()},
                np.array([[t]]), np.array([float(info["is_success"])]), np.array([last]), [info])


def colour_of(img: torch.Tensor | np.ndarray) -> tuple[int, ...]:
    return tuple(int(c) for c in np.asarray(img).reshape(-1, 3)[0])


def items(batch):
    """Per sampled item: (label, goal colour, outcome colour, action = step index, reward, done)."""
    s = batch.samples
    return [(Label(int(batch.labels[i])), colour_of(s.observations["desired_goal"][i]),
             colour_of(s.next_observations["achieved_goal"][i]), int(s.actions[i, 0]), float(s.rewards[i, 0]),
             float(s.dones[i, 0])) for i in range(len(batch.labels))]


def half(colour: tuple) -> tuple:
    return tuple(c // 2 for c in colour)


# -- the schemes -----------------------------------------------------------------------------------------------
def test_posthoc_labels_only_grasps_that_held_something_with_their_own_outcome() -> None:
    buf = make_buffer(schemes=("pl",), model=None)
    add_episode(buf, RED, YELLOW, n_steps=2)  # held yellow while asked for red
    add_episode(buf, GREEN, None, n_steps=1, scene0=10)  # a miss
    seen: Counter[tuple[Label, int]] = Counter()
    for label, goal, out, step, reward, done in items(buf.sample_labeled(600)):
        if goal == GREEN:  # the miss: only its commanded goal, reward 0
            assert (label, out, reward, done) == (Label.COMMANDED, EMPTY, 0.0, 1.0)
        else:  # the hold: relabeled with its own outcome, never with the commanded red (no label known)
            assert label == Label.POSTHOC and goal == half(YELLOW)
            assert reward == (1.0 if step == 1 else 0.0)
        seen[(label, step)] += 1
    assert set(seen) == {(Label.COMMANDED, 0), (Label.POSTHOC, 0), (Label.POSTHOC, 1)}
    # uniform over the three labeled tuples
    assert all(abs(n / 600 - 1 / 3) < 0.07 for n in seen.values())


def test_embedding_similarity_scores_the_commanded_goal_after_a_hold() -> None:
    buf = make_buffer(schemes=("pl", "es"))
    add_episode(buf, RED, YELLOW, n_steps=2)
    add_episode(buf, GREEN, None, scene0=10)
    batch = buf.sample_labeled(1000)
    by_label: Counter[Label] = Counter()
    for i, (label, goal, _, step, reward, _) in enumerate(items(batch)):
        by_label[label] += 1
        if label == Label.COMMANDED and goal == RED:
            expected = cos(RED, YELLOW) if step == 1 else 0.0
            assert reward == pytest.approx(expected, abs=1e-6)
            if step == 1:
                assert batch.similarity[i] == pytest.approx(1 / np.sqrt(2), abs=1e-6)
        elif label == Label.COMMANDED:
            assert goal == GREEN and reward == 0.0 and np.isnan(batch.similarity[i])  # a miss is never embedded
        else:
            assert goal == half(YELLOW) and reward == (1.0 if step == 1 else 0.0)
    # the hold has 2 steps x 2 labels, the miss 1 x 1: 2 of the 5 labeled tuples are posthoc
    assert abs(by_label[Label.POSTHOC] / 1000 - 2 / 5) < 0.05


@pytest.mark.parametrize(("threshold", "expected"), [(0.7, 1.0), (0.75, 0.0)])
def test_threshold_turns_the_similarity_into_a_binary_reward(threshold: float, expected: float) -> None:
    buf = make_buffer(schemes=("es",), threshold=threshold)
    add_episode(buf, RED, YELLOW)  # cos = 0.7071
    rewards = {r for _, _, _, _, r, _ in items(buf.sample_labeled(20))}
    assert rewards == {expected}


@pytest.mark.parametrize("aux_reward", ["es", "zero"])
def test_auxiliary_goals_are_other_goals_of_the_buffer(aux_reward: str) -> None:
    buf = make_buffer(schemes=("pl", "aux", "es"), aux_reward=aux_reward)
    add_episode(buf, RED, YELLOW)
    add_episode(buf, GREEN, None, scene0=10)
    add_episode(buf, BLUE, None, scene0=20)
    add_episode(buf, RED, None, scene0=30)  # the same goal image again: one member of the goal set
    aux_goals: Counter[tuple[int, ...]] = Counter()
    for label, goal, out, _, reward, _ in items(buf.sample_labeled(3000)):
        if label != Label.AUXILIARY:
            continue
        assert out == half(YELLOW)  # only the hold gets auxiliary goals
        assert goal != RED  # never its own goal
        aux_goals[goal] += 1
        expected = {GREEN: cos(GREEN, YELLOW), BLUE: 0.0}[goal] if aux_reward == "es" else 0.0
        assert reward == pytest.approx(expected, abs=1e-6)
    assert set(aux_goals) == {GREEN, BLUE}
    assert abs(aux_goals[GREEN] / sum(aux_goals.values()) - 0.5) < 0.1


def test_no_auxiliary_goal_while_the_buffer_holds_a_single_goal() -> None:
    buf = make_buffer(schemes=("pl", "aux"), aux_reward="zero", model=None)
    add_episode(buf, RED, YELLOW)
    assert {label for label, *_ in items(buf.sample_labeled(50))} == {Label.POSTHOC}


def test_oracle_scores_commanded_and_auxiliary_goals_by_identity() -> None:
    buf = make_buffer(schemes=("aux",), oracle=True, model=None)
    add_episode(buf, RED, YELLOW)  # the wrong object
    add_episode(buf, YELLOW, YELLOW, scene0=10)  # the right one
    for label, goal, out, _, reward, _ in items(buf.sample_labeled(400)):
        if label == Label.COMMANDED:
            assert reward == (1.0 if goal == YELLOW else 0.0)
        else:  # each hold's auxiliary goal is the other episode's goal; yellow is right for both holds
            assert label == Label.AUXILIARY and out == half(YELLOW)
            assert reward == (1.0 if goal == YELLOW else 0.0)


def test_oracle_counts_an_auxiliary_goal_reached_when_a_grasp_lifted_it_with_another_object() -> None:
    """A grasp that lifted yellow and blue together (``grasped_object`` names yellow, the first): the other episode's
    goal, blue, is among what it lifted, so its auxiliary reward is 1; an info without ``held_objects`` (an older
    recording) knows only yellow.
    """
    for held, blue_reward in (([ID[YELLOW], ID[BLUE]], 1.0), (None, 0.0)):
        buf = make_buffer(schemes=("aux",), oracle=True, model=None)
        info = {"grasp_success": True, "is_success": False, "goal_object": ID[RED], "grasped_object": ID[YELLOW]}
        if held is not None:
            info["held_objects"] = held
        obs = {"observation": scene(0), "desired_goal": image(RED, SIZE), "achieved_goal": image(EMPTY, SIZE)}
        next_obs = {**obs, "observation": scene(1), "achieved_goal": outcome(YELLOW, SIZE)}
        buf.add({k: v[None] for k, v in obs.items()}, {k: v[None] for k, v in next_obs.items()}, np.array([[0]]),
                np.array([0.0]), np.array([True]), [info])
        add_episode(buf, BLUE, None, scene0=10)  # a miss whose goal, blue, is the first episode's auxiliary goal
        aux = [(goal, reward) for label, goal, _, _, reward, _ in items(buf.sample_labeled(400))
               if label == Label.AUXILIARY]
        assert aux and {r for g, r in aux if g == BLUE} == {blue_reward}
        assert {r for g, r in aux if g != BLUE} <= {0.0}


def test_closed_loop_episodes_of_many_steps_are_labeled_as_a_hand_count_says() -> None:
    """Closed-loop episodes: each step a tuple per label, the reward on the grasp step only. Hand count with PL, Aux
    and ES: a 5-step hold of yellow asked for red (5 steps x 3 labels), a 4-step miss (4 commanded), a 5-step hold of
    the goal, blue (15), a 3-step episode cut by the time limit (3 commanded, never terminal): 37 tuples, drawn
    uniformly; 6 of them are grasp steps of a hold (a commanded, a posthoc and an auxiliary tuple each)."""
    buf = make_buffer(size=64, schemes=("pl", "aux", "es"))
    add_episode(buf, RED, YELLOW, n_steps=5)
    add_episode(buf, GREEN, None, n_steps=4, scene0=10)
    add_episode(buf, BLUE, BLUE, n_steps=5, scene0=20)
    add_episode(buf, RED, None, n_steps=3, truncated=True, scene0=30)
    n = 37_000
    batch = buf.sample_labeled(n)
    count: Counter[tuple[int, Label]] = Counter()
    grasp_steps = 0
    for i, (label, goal, _, step, reward, done) in enumerate(items(batch)):
        episode = int(batch.samples.observations["observation"][i].reshape(-1)[0]) // 10
        count[(episode, label)] += 1
        last = step == (5, 4, 5, 3)[episode] - 1
        assert done == (1.0 if last and episode != 3 else 0.0)
        if not last or episode in (1, 3):
            assert reward == 0.0
        else:
            grasp_steps += 1
            if label == Label.POSTHOC:
                assert reward == 1.0
            elif label == Label.COMMANDED:
                assert reward == pytest.approx(cos(goal, YELLOW if episode == 0 else BLUE), abs=1e-6)
    expected = {(0, Label.COMMANDED): 5, (0, Label.POSTHOC): 5, (0, Label.AUXILIARY): 5, (1, Label.COMMANDED): 4,
                (2, Label.COMMANDED): 5, (2, Label.POSTHOC): 5, (2, Label.AUXILIARY): 5, (3, Label.COMMANDED): 3}
    assert set(count) == set(expected)
    for key, k in expected.items():  # binomial: 4 standard errors is at most 0.004 of n here
        assert abs(count[key] / n - k / 37) < 0.006, (key, count[key] / n, k / 37)
    assert abs(grasp_steps / n - 6 / 37) < 0.008


# -- episodes, truncation, seeding -------------------------------------------------------------------------------
def test_episode_boundaries_unfinished_and_overwritten_episodes() -> None:
    buf = make_buffer(size=5, schemes=("pl",), model=None)
    with pytest.raises(RuntimeError, match="end of the first episode"):
        buf.sample_labeled(1)
    add_episode(buf, RED, YELLOW, n_steps=3)  # rows 0-2
    add_episode(buf, GREEN, BLUE, n_steps=2, scene0=10)  # rows 3-4
    # each episode is relabeled with its own outcome, not its neighbour's
    obs_levels: dict[tuple[int, ...], set[int]] = {}
    batch = buf.sample_labeled(200)
    for i, (_, goal, *_rest) in enumerate(items(batch)):
        obs_levels.setdefault(goal, set()).add(int(batch.samples.observations["observation"][i].reshape(-1)[0]))
    assert obs_levels == {half(YELLOW): {0, 1, 2}, half(BLUE): {10, 11}}
    n_goal_images = len(buf.stores["desired_goal"])
    # a new, unfinished episode overwrites row 0: the red episode can no longer be sampled, and an unfinished
    # episode never is
    add_episode(buf, RED, None, n_steps=2, truncated=True, scene0=20)
    obs = {"observation": scene(30)[None], "desired_goal": image(BLUE, SIZE)[None],
           "achieved_goal": image(EMPTY, SIZE)[None]}
    buf.add(obs, obs, np.array([[0]]), np.array([0.0]), np.array([False]), [{"grasp_success": False}])
    goals = {goal for _, goal, *_ in items(buf.sample_labeled(200))}
    assert goals == {half(BLUE), RED}
    # the red episode's outcome went with its last row; blue arrived: as many goal-store images as before
    store = buf.stores["desired_goal"]
    assert len(store) == n_goal_images == 5
    held = [store.data[s] for s in np.flatnonzero(store.refcount)]
    assert not any(np.array_equal(h, outcome(YELLOW, SIZE)) for h in held)


def test_truncated_episodes_bootstrap_and_terminated_ones_do_not() -> None:
    buf = make_buffer(schemes=("pl", "es"))
    add_episode(buf, RED, None, n_steps=2, truncated=True)
    add_episode(buf, GREEN, GREEN, n_steps=2, scene0=10)
    for label, goal, _, step, reward, done in items(buf.sample_labeled(300)):
        if goal == RED:
            assert label == Label.COMMANDED and reward == 0.0 and done == 0.0  # time limit: not terminal
        else:
            assert done == (1.0 if step == 1 else 0.0)
            assert reward == (1.0 if step == 1 else 0.0)  # cos(green, green) = PL = 1


def test_sampling_is_seeded() -> None:
    def batch(seed: int) -> list:
        buf = make_buffer(schemes=("pl", "aux", "es"), seed=seed)
        add_episode(buf, RED, YELLOW, n_steps=3)
        add_episode(buf, GREEN, None, n_steps=2, scene0=10)
        add_episode(buf, BLUE, BLUE, n_steps=1, scene0=20)
        return items(buf.sample_labeled(64))

    assert batch(3) == batch(3)
    assert batch(3) != batch(4)


def test_pickled_buffer_samples_the_same_batch() -> None:
    buf = make_buffer(schemes=("pl", "es"))
    add_episode(buf, RED, YELLOW, n_steps=2)
    add_episode(buf, GREEN, None, scene0=10)
    copy = pickle.loads(pickle.dumps(buf))
    assert items(copy.sample_labeled(32)) == items(buf.sample_labeled(32))


def test_two_envs_keep_their_episodes_apart() -> None:
    buf = make_buffer(n_envs=2, schemes=("pl",), model=None)
    goals = (RED, GREEN)
    for t in range(2):  # env 0 grasps yellow at t=1; env 1 misses at every step (two one-step episodes)
        obs: dict[str, list[np.ndarray]] = {}
        nxt: dict[str, list[np.ndarray]] = {}
        infos = []
        for e in range(2):
            held = e == 0 and t == 1
            obs.setdefault("observation", []).append(scene(10 * e + t))
            obs.setdefault("desired_goal", []).append(image(goals[e], SIZE))
            obs.setdefault("achieved_goal", []).append(image(EMPTY, SIZE))
            nxt.setdefault("observation", []).append(scene(10 * e + t + 1))
            nxt.setdefault("desired_goal", []).append(image(goals[e], SIZE))
            nxt.setdefault("achieved_goal", []).append(outcome(YELLOW, SIZE) if held else image(EMPTY, SIZE))
            infos.append({"grasp_success": held})
        done = np.array([t == 1, True])
        buf.add({k: np.stack(v) for k, v in obs.items()}, {k: np.stack(v) for k, v in nxt.items()},
                np.array([[t], [t]]), np.zeros(2), done, infos)
    batch = buf.sample_labeled(200)
    for i, (label, goal, _, step, reward, _) in enumerate(items(batch)):
        if batch.env_indices[i] == 0:
            assert label == Label.POSTHOC and goal == half(YELLOW) and reward == float(step == 1)
        else:
            assert label == Label.COMMANDED and goal == GREEN and reward == 0.0


# -- storage -----------------------------------------------------------------------------------------------------
def test_images_are_stored_once_and_smaller_than_stock_her() -> None:
    n_steps = 4
    buf = make_buffer(size=64, schemes=("pl",), model=None)
    stock = HerReplayBuffer(64, SPACE, spaces.Discrete(5), env=None, device="cpu")  # type: ignore[arg-type]
    add_episode(buf, RED, YELLOW, n_steps=n_steps)
    assert len(buf.stores["desired_goal"]) == 3  # the goal, the empty gripper and the outcome, each once
    assert len(buf.stores["observation"]) == n_steps + 1  # each scene once, though it is s' and then s
    assert buf.stores["desired_goal"] is buf.stores["achieved_goal"]
    image_bytes = SIZE * SIZE * 3
    assert stock.observations["desired_goal"].nbytes == 64 * image_bytes
    assert replay_buffer_nbytes(buf) < replay_buffer_nbytes(stock)


def test_channels_first_images_give_the_same_rewards() -> None:
    chw = spaces.Box(0, 255, (3, SIZE, SIZE), np.uint8)
    buf = make_buffer(space=spaces.Dict({"observation": chw, "desired_goal": chw, "achieved_goal": chw}),
                      schemes=("es",))
    info = {"grasp_success": True}
    obs = {"observation": scene(0), "desired_goal": image(RED, SIZE), "achieved_goal": image(EMPTY, SIZE)}
    nxt = {"observation": scene(1), "desired_goal": image(RED, SIZE), "achieved_goal": outcome(YELLOW, SIZE)}
    buf.add({k: np.moveaxis(v, -1, 0)[None] for k, v in obs.items()},
            {k: np.moveaxis(v, -1, 0)[None] for k, v in nxt.items()}, np.array([[0]]), np.zeros(1),
            np.array([True]), [info])
    rewards = buf.sample_labeled(5).samples.rewards
    assert torch.allclose(rewards, torch.full((5, 1), cos(RED, YELLOW)), atol=1e-6)


def test_each_image_is_embedded_once() -> None:
    model = QuadrantColourEmbedder()
    buf = make_buffer(schemes=("pl", "es"), model=model)
    add_episode(buf, RED, YELLOW, n_steps=3)
    for _ in range(5):
        buf.sample_labeled(64)
    assert model.n_embedded == 2  # the red goal and the yellow outcome; nothing else is ever scored


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"schemes": "pl"}, "sequence of names"),
        ({"schemes": ("pl", "her")}, "distinct names"),
        ({"schemes": ("es",), "model": None}, "pass model="),
        ({"schemes": ("es",), "oracle": True}, "drop 'es'"),
        ({"schemes": ("aux",)}, "no label"),
        ({"aux_reward": "one"}, "aux_reward"),
        ({"threshold": 2.0}, "threshold"),
    ],
)
def test_bad_arguments_say_what_was_expected(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make_buffer(**kwargs)


def test_oracle_needs_identities_in_info() -> None:
    buf = make_buffer(schemes=(), oracle=True, model=None)
    obs = {"observation": scene(0)[None], "desired_goal": image(RED, SIZE)[None],
           "achieved_goal": image(EMPTY, SIZE)[None]}
    with pytest.raises(ValueError, match="goal_object"):
        buf.add(obs, obs, np.array([[0]]), np.zeros(1), np.array([True]), [{"grasp_success": False}])


# -- stock SB3 algorithms --------------------------------------------------------------------------------------
SMALL_POLICY = {"net_arch": [32], "features_extractor_kwargs": {"cnn_output_dim": 16}}


def test_stock_dqn_learns_with_the_buffer_on_the_toy_env() -> None:
    env = make_vec_env(ColourGraspEnv, n_envs=2, seed=0)
    model = DQN("MultiInputPolicy", env, buffer_size=500, learning_starts=50, batch_size=16, train_freq=4,
                policy_kwargs=SMALL_POLICY, replay_buffer_class=GoalRelabelingReplayBuffer,
                replay_buffer_kwargs={"model": QuadrantColourEmbedder(), "schemes": ("pl", "aux", "es"), "seed": 0},
                seed=0, device="cpu")
    model.learn(300)
    buf = model.replay_buffer
    assert isinstance(buf, GoalRelabelingReplayBuffer) and buf.pos > 0
    batch = buf.sample_labeled(64)
    # SB3 transposed the images to CHW; the posthoc goals are outcome images (half-bright colours)
    goals = batch.samples.observations["desired_goal"]
    assert goals.shape[1:] == (3, 36, 36)
    posthoc = batch.labels == Label.POSTHOC
    assert posthoc.any() and int(goals[posthoc].max()) == 100 and int(goals[~posthoc].max()) == 200
    assert model._n_updates > 0


def test_stock_sac_learns_with_the_buffer_continuous() -> None:
    env = make_vec_env(ColourGraspEnv, n_envs=1, seed=0, env_kwargs={"continuous": True})
    model = SAC("MultiInputPolicy", env, buffer_size=400, learning_starts=50, batch_size=16, gradient_steps=1,
                train_freq=2, policy_kwargs=SMALL_POLICY, replay_buffer_class=GoalRelabelingReplayBuffer,
                replay_buffer_kwargs={"model": QuadrantColourEmbedder(), "schemes": ("pl", "es"), "seed": 0},
                seed=0, device="cpu")
    model.learn(200)
    batch = model.replay_buffer.sample_labeled(128)  # type: ignore[union-attr]
    posthoc = batch.labels == Label.POSTHOC
    assert posthoc.any()
    # a posthoc goal is an outcome image (half-bright), whatever the commanded goal was
    goals = batch.samples.observations["desired_goal"][posthoc].reshape(int(posthoc.sum()), 3, -1)[:, :, 0]
    assert int(goals.max()) == 100


def _small_policy() -> dict:
    """A fresh SMALL_POLICY (SAC adds ``use_sde`` to the dict it is given, and DQN refuses it)."""
    return {"net_arch": [32], "features_extractor_kwargs": {"cnn_output_dim": 16}}


def test_the_buffer_takes_its_model_from_a_grasp2vec_reward_wrapped_env() -> None:
    from g2v_sb3.reward.rewards import Grasp2VecReward

    embedder = QuadrantColourEmbedder()
    env = make_vec_env(ColourGraspEnv, n_envs=2, seed=0, wrapper_class=Grasp2VecReward,
                       wrapper_kwargs={"model": embedder})
    model = DQN("MultiInputPolicy", env, buffer_size=200, learning_starts=20, batch_size=8,
                policy_kwargs=_small_policy(), replay_buffer_class=GoalRelabelingReplayBuffer, seed=0,
                device="cpu")  # no replay_buffer_kwargs
    assert model.replay_buffer.model is embedder  # type: ignore[union-attr]
    model.learn(60)
    batch = model.replay_buffer.sample_labeled(64)  # type: ignore[union-attr]
    scored = ~np.isnan(batch.similarity)
    assert scored.any()  # ES rewards came from the wrapper's embedder: cosines of the quadrant colours
    goals = batch.samples.observations["desired_goal"][scored]
    outcomes = batch.samples.next_observations["achieved_goal"][scored]
    expected = [cos(embedder.embed_outcome(g[None].float() / 255)[0], embedder.embed_outcome(o[None].float() / 255)[0])
                for g, o in zip(goals, outcomes, strict=True)]
    assert np.allclose(batch.similarity[scored], expected, atol=1e-5)
    with pytest.raises(ValueError, match="Grasp2VecReward"):
        DQN("MultiInputPolicy", make_vec_env(ColourGraspEnv, n_envs=1, seed=0), buffer_size=50,
            policy_kwargs=_small_policy(), replay_buffer_class=GoalRelabelingReplayBuffer, device="cpu")
