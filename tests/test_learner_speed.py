"""The learner's faster forward pass computes the same function: the critic's trunk against the concatenating
reference (``benchmarks/studies/learner_speed.py``'s baseline), channels-last training against contiguous, and the
pooled goal CNN's 32 px reading against a hand-made 2x2 average."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from benchmarks.studies.learner_speed import ConcatCritic, SyntheticStore, make_learner
from g2v_sb3.instance.critic import GoalGraspCritic, PooledGoalEncoder


@pytest.mark.parametrize("conditioning", ["none", "image", "embedding"])
@pytest.mark.parametrize("scene", ["grasp2vec", "own"])
def test_the_trunk_equals_the_concatenated_heatmap_reference(conditioning: str, scene: str) -> None:
    torch.manual_seed(0)
    critic = GoalGraspCritic(conditioning=conditioning, scene=scene, goal_encoder="pooled").eval()
    reference = ConcatCritic(conditioning=conditioning, scene=scene, goal_encoder="pooled").eval()
    reference.load_state_dict(critic.state_dict())
    s = torch.rand(4, 128, 16, 16) if scene == "grasp2vec" else torch.rand(4, 3, 64, 64)
    goal = {"none": None, "embedding": torch.rand(4, 128), "image": torch.rand(4, 3, 64, 64)}[conditioning]
    actions = torch.rand(4, 7, 3) * 2 - 1
    with torch.no_grad():
        mine = critic.head(critic.encode(s, goal), actions)
        ref = reference.head(reference.encode(s, goal), actions)
    assert mine.shape == (4, 7)
    torch.testing.assert_close(mine, ref, rtol=1e-5, atol=1e-5)


def test_channels_last_training_follows_the_contiguous_one() -> None:
    store = SyntheticStore(n=200, tuples=500)
    fast = make_learner("pooled")
    slow = make_learner("pooled")
    slow.memory_format = torch.contiguous_format
    slow.critic = slow.critic.to(memory_format=torch.contiguous_format)  # type: ignore[call-overload]
    slow.optimizer = torch.optim.Adam(slow.critic.parameters(), lr=slow.config.lr)
    losses = [(fast.step(store), slow.step(store)) for _ in range(5)]  # type: ignore[arg-type]
    a, b = np.array(losses).T
    np.testing.assert_allclose(a, b, rtol=1e-4)
    # the weights handed to collectors are plain contiguous copies, not views of the training parameters
    w = fast.weights()
    assert all(v.is_contiguous() for v in w.values())
    name = next(k for k, v in w.items() if v.dim() == 4)
    before = w[name].clone()
    fast.step(store)  # type: ignore[arg-type]
    assert torch.equal(w[name], before)


def test_the_pooled_goal_cnn_reads_64_px_goals_as_their_2x2_means_at_32() -> None:
    torch.manual_seed(0)
    encoder = PooledGoalEncoder(image_size=32).eval()
    images = torch.rand(3, 3, 64, 64)
    by_hand = images.reshape(3, 3, 32, 2, 32, 2).mean(dim=(3, 5))
    with torch.no_grad():
        torch.testing.assert_close(encoder(images), encoder(by_hand))
        assert not torch.allclose(encoder(images), encoder(torch.rand(3, 3, 32, 32)))



def test_the_stride_2_goal_cnn_is_the_pooled_one_read_at_every_other_place_for_half_the_multiply_adds() -> None:
    """With the same weights, ``pooled_s2``'s feature map is ``pooled``'s at even rows and columns (a stride-2
    convolution is the stride-1 one subsampled); its convolutions cost 10,059,776 multiply-adds a 64 px goal image
    against 18,710,528 (counted by hand: 32^2*32*3*25 + 16^2*64*32*9 + {16^2, 8^2}*64*64*9 + {16^2, 8^2}*128*64)."""
    torch.manual_seed(0)
    dense, strided = PooledGoalEncoder().eval(), PooledGoalEncoder(third_stride=2).eval()
    strided.load_state_dict(dense.state_dict())  # the same parameters, shape for shape
    images = torch.rand(2, 3, 64, 64)
    with torch.no_grad():
        torch.testing.assert_close(strided.net(images), dense.net(images)[:, :, ::2, ::2])

    def multiply_adds(encoder: PooledGoalEncoder) -> int:
        total = 0

        def count(module: torch.nn.Module, inputs: tuple[torch.Tensor, ...], output: torch.Tensor) -> None:
            nonlocal total
            assert isinstance(module, torch.nn.Conv2d)
            k = module.kernel_size[0] * module.kernel_size[1]
            total += output.shape[2] * output.shape[3] * module.out_channels * module.in_channels * k

        hooks = [m.register_forward_hook(count) for m in encoder.net if isinstance(m, torch.nn.Conv2d)]
        with torch.no_grad():
            encoder(torch.rand(1, 3, 64, 64))
        for h in hooks:
            h.remove()
        return total

    assert multiply_adds(dense) == 18_710_528 and multiply_adds(strided) == 10_059_776
    critic = GoalGraspCritic(conditioning="image", goal_encoder="pooled_s2")
    assert isinstance(critic.goal_encoder, PooledGoalEncoder) and critic.settings()["goal_encoder"] == "pooled_s2"
    with pytest.raises(ValueError, match="third_stride=3"):
        PooledGoalEncoder(third_stride=3)
