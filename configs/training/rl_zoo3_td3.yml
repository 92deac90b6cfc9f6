# rl-baselines3-zoo hyperparameters for TD3 on the SoftContact IDs, keyed by env ID (see
# rl_zoo3_ppo.yml); the values are configs/training/agents.yaml's td3 block (its
# action_noise_std is the zoo's noise_type/noise_std).
#
#   python -m rl_zoo3.train --algo td3 --env SoftContact/RandomTissue-v0 \
#       --gym-packages softcontact_env -conf configs/training/rl_zoo3_td3.yml -f logs/
SoftContact/RandomTissue-v0: &td3
  env_kwargs: {backend: reduced}
  n_envs: 16
  n_timesteps: !!float 6e4
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 100.0, epsilon: !!float 1e-12}
  gamma: 0.99
  learning_rate: !!float 3e-4
  learning_starts: 2000
  batch_size: 256
  buffer_size: 100000
  train_freq: 1
  gradient_steps: 4
  noise_type: normal
  noise_std: 0.1
  policy_kwargs: {net_arch: [64, 64]}
SoftContact/StaticCubes-v0: *td3
SoftContact/PulsatingMembrane-v0: *td3
SoftContact/Cardiac-v0: *td3
SoftContact/ArrhythmicHeart-v0: *td3
