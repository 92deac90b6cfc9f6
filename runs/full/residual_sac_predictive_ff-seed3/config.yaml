command: softcontact-train --algo residual_sac_predictive_ff --seed 3 --budget full
  --out runs/full/residual_sac_predictive_ff-seed3
hyperparams:
  agent: residual_sac_predictive_ff
  seed: 3
  budget: full
  algo: sac
  domain_randomization: {}
  frame_stack: 1
  residual: predictive_ff
  residual_scale: 0.3
  scenario: random_tissue
  action_mode: gains_ff
  n_envs: 8
  total_timesteps: 400000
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
    use_sde: false
  batch_size: 256
  buffer_size: 100000
  learning_starts: 1000
  tau: 0.005
  train_freq: 1
  gradient_steps: 2
versions:
  softcontact: 0.1.0
  stable_baselines3: 2.9.2
  torch: 2.13.0+cpu
  numpy: 2.4.6
