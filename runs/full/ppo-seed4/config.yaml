command: softcontact-train --algo ppo --seed 4 --budget full --out runs/full/ppo-seed4
hyperparams:
  agent: ppo
  seed: 4
  budget: full
  algo: ppo
  domain_randomization: {}
  frame_stack: 1
  residual: none
  residual_scale: 1.0
  scenario: random_tissue
  action_mode: gains
  n_envs: 64
  total_timesteps: 4000000
  normalize:
    norm_obs: true
    norm_reward: true
    clip_obs: 10.0
    clip_reward: 100.0
    gamma: 0.99
    epsilon: 1.0e-12
  eval_freq: 10000
  n_eval_episodes: 8
  observe_estimator: none
  observe_motion: none
  policy: MlpPolicy
  learning_rate: 0.0003
  gamma: 0.99
  policy_kwargs:
    net_arch:
    - 64
    - 64
  batch_size: 512
  ent_coef: 0.0
  n_steps: 64
  n_epochs: 5
  gae_lambda: 0.95
  clip_range: 0.2
versions:
  softcontact: 0.1.0
  stable_baselines3: 2.9.2
  torch: 2.13.0+cpu
  numpy: 2.4.6
