"""SB3's SAC on closed-loop indiscriminate grasping (RL Zoo3's python format; :mod:`g2v_sb3.qtopt.hyperparams`).
Its images are 32 px: the scene goes through :class:`~g2v_sb3.qtopt.SmallCnn` (SB3's NatureCNN needs 36 px).
"""

from g2v_sb3.qtopt.extractors import SmallCnn
from g2v_sb3.qtopt.hyperparams import COMMON, ENV_ID, ENV_KWARGS

hyperparams = {
    ENV_ID: dict(policy="CnnPolicy", env_kwargs=ENV_KWARGS["sac"],
                 buffer_size=COMMON["n_timesteps"] + 10, tau=0.005,
                 policy_kwargs=dict(features_extractor_class=SmallCnn), **COMMON),
}
