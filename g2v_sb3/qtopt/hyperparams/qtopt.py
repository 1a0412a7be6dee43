"""QT-Opt on closed-loop indiscriminate grasping (RL Zoo3's python format; :mod:`g2v_sb3.qtopt.hyperparams`)."""

from g2v_sb3.qtopt.hyperparams import COMMON, ENV_ID, ENV_KWARGS

hyperparams = {
    ENV_ID: dict(policy="CnnPolicy", env_kwargs=ENV_KWARGS["qtopt"],
                 buffer_size=COMMON["n_timesteps"] + 10, tau=0.005, exploration_fraction=0.3,
                 exploration_initial_eps=1.0, exploration_final_eps=0.1, **COMMON),
}
