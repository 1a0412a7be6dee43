"""SB3's DQN on closed-loop indiscriminate grasping with the discrete control (RL Zoo3's python format;
:mod:`g2v_sb3.qtopt.hyperparams`). Its images are 32 px: the scene goes through :class:`~g2v_sb3.qtopt.SmallCnn`.
"""

from g2v_sb3.qtopt.extractors import SmallCnn
from g2v_sb3.qtopt.hyperparams import COMMON, ENV_ID, ENV_KWARGS

hyperparams = {
    ENV_ID: dict(policy="CnnPolicy", env_kwargs=ENV_KWARGS["dqn"],
                 buffer_size=COMMON["n_timesteps"] + 10, exploration_fraction=0.3,
                 exploration_initial_eps=1.0, exploration_final_eps=0.1, target_update_interval=250,
                 policy_kwargs=dict(features_extractor_class=SmallCnn), **COMMON),
}
