# rl-baselines3-zoo hyperparameters for PPO on the SoftContact IDs, keyed by env ID like the
# zoo's own hyperparams/ppo.yml. The values are configs/training/agents.yaml's (softcontact-train);
# the zoo steps one env per SB3 DummyVecEnv slot, softcontact-train the batched reduced backend.
#
#   python -m rl_zoo3.train --algo ppo --env SoftContact/RandomTissue-v0 \
#       --gym-packages softcontact_env -conf configs/training/rl_zoo3_ppo.yml -f logs/
#
# env_kwargs go to gym.make (here: the fast reduced backend; the pybullet arm is the default).
SoftContact/RandomTissue-v0: &ppo
  env_kwargs: {backend: reduced}
  n_envs: 64
  n_timesteps: !!float 4e5
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 100.0, epsilon: !!float 1e-12}
  gamma: 0.99
  learning_rate: !!float 3e-4
  n_steps: 64
  batch_size: 512
  n_epochs: 5
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64]}
SoftContact/StaticCubes-v0: *ppo
SoftContact/PulsatingMembrane-v0: *ppo
SoftContact/Cardiac-v0: *ppo
SoftContact/ArrhythmicHeart-v0: *ppo
