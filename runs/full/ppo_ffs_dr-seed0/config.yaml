command: softcontact-train --algo ppo_ffs_dr --seed 0 --budget full --out runs/full/ppo_ffs_dr-seed0
hyperparams:
  agent: ppo_ffs_dr
  seed: 0
  budget: full
  algo: ppo
  domain_randomization:
    robot.total_delay_s:
      factor:
      - 0.7
      - 1.3
    robot.natural_frequency_rad_s:
      factor:
      - 0.5
      - 2.0
    robot.damping_ratio:
      factor:
      - 0.7
      - 1.2
    sensor.noise_std_n:
      factor:
      - 0.5
      - 2.0
  domain_randomization_groups: 16
  frame_stack: 1
  residual: none
  residual_scale: 1.0
  scenario: random_tissue
  action_mode: gains_ff
  n_envs: 256
  total_timesteps: 6144000
  normalize:
    norm_obs: true
    norm_reward: true
    clip_obs: 10.0
    clip_reward: 100.0
    gamma: 0.99
    epsilon: 1.0e-12
  eval_freq: 3000
  n_eval_episodes: 8
  observe_estimator: rls
  observe_motion: predictive_ff
  policy: MlpPolicy
  learning_rate: 0.0005573493145296228
  gamma: 0.9915532303587711
  policy_kwargs:
    net_arch:
    - 64
    - 64
    log_std_init: -1.549565077145642
  batch_size: 2048
  ent_coef: 2.7127325644838573e-06
  n_steps: 64
  n_epochs: 1
  gae_lambda: 0.9957956745464952
  clip_range: 0.2
versions:
  softcontact: 0.1.0
  stable_baselines3: 2.9.2
  torch: 2.13.0+cpu
  numpy: 2.4.6
