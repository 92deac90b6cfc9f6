# Hyperparameters of the learned gain-scheduling agents (stable-baselines3; for rl_zoo3: rl_zoo3_*.yml):
# `default` applies to every algorithm, each algorithm's block overrides it. The agents train
# on the batched reduced backend (agents.vec_env.BatchedVecEnv) over the procedural
# `random_tissue` scenario's train seeds and are evaluated on every scenario (held-out test
# seeds for random_tissue) and on both backends by the leaderboard.
#
# Keys of the env/run (not passed to SB3): scenario, action_mode, n_envs, total_timesteps,
# normalize (VecNormalize arguments), eval_freq (env steps per sub-env between evaluations),
# n_eval_episodes (evaluated on the same held-out validation seeds every time, see
# agents/evaluation.py). Everything else goes to the algorithm's constructor.
#
# `budgets`: `default` is what `make benchmark` trains; `full` (10x the timesteps, the same
# number of evaluations) is for a night or a Ray cluster: `softcontact-bench --config full`
# or `softcontact-train --budget full`. Each scales total_timesteps and eval_freq.
budgets:
  default: {timesteps_factor: 1.0}
  full: {timesteps_factor: 10.0}

default:
  scenario: random_tissue
  action_mode: gains
  n_envs: 16
  total_timesteps: 100000
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, gamma: 0.99}
  eval_freq: 1000
  n_eval_episodes: 8
  policy: MlpPolicy
  gamma: 0.99
  learning_rate: 3.0e-4
  policy_kwargs: {net_arch: [64, 64]}

ppo:
  n_envs: 64
  total_timesteps: 400000
  n_steps: 64
  batch_size: 512
  n_epochs: 5
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0

sac:
  total_timesteps: 60000
  learning_starts: 2000
  batch_size: 256
  buffer_size: 100000
  train_freq: 1
  gradient_steps: 4
  tau: 0.005

td3:
  total_timesteps: 60000
  learning_starts: 2000
  batch_size: 256
  buffer_size: 100000
  train_freq: 1
  gradient_steps: 4
  action_noise_std: 0.1
