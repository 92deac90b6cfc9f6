# Hyperparameters of the learned gain-scheduling agents (stable-baselines3; for rl_zoo3: rl_zoo3_*.yml):
# `default` applies to every algorithm, each algorithm's block overrides it. The agents train
# on the batched reduced backend (agents.vec_env.BatchedVecEnv) over the procedural
# `random_tissue` scenario's train seeds and are evaluated on every scenario (held-out test
# seeds for random_tissue) and on both backends by the leaderboard.
#
# Every block but `default` and `budgets` is an agent (softcontact-train --algo NAME, the
# benchmark's agents.algos): its `algo` is the SB3 / sb3-contrib algorithm (sac, ppo, td3,
# tqc, recurrent_ppo; default: the block's name). Agent options: `frame_stack` (the agent sees
# its last N observations, SB3 VecFrameStack; 1 = one), `action_mode: gains_ff` (the
# feed-forward velocity action), `residual` (a baselines.policies name, e.g. adaptive_rls or
# predictive_ff: the agent's action, scaled by `residual_scale`, is added to that reference
# policy's, starting from zero; agents/residual.py; `none`: no reference),
# `domain_randomization` (scenario overrides drawn at every training reset, agents/
# randomization.py; {} = none; evaluation stays on the nominal scenario), `actor_output_init`
# (a from-scratch agent's actor output layer drawn from U[-x, x], DDPG's 3e-3: its first
# actions near 0, the middle of every action coordinate; unset: SB3's init),
# `bias_integrator_s` (gains_ff agents: a second force-error integrator on the feed-forward
# action, time constant in s, agents/integrator.py; unset: none), `reward_overrides` (the
# task's reward weights the agent trains and is validated with instead of its scenario's:
# weight_overshoot, overshoot_tolerance_n, weight_action_rate, weight_unsafe; the leaderboard
# scores it on the shipped scenarios all the same).
#
# Keys of the env/run (not passed to SB3): scenario, action_mode, n_envs, total_timesteps,
# normalize (VecNormalize arguments), eval_freq (env steps per sub-env between evaluations),
# n_eval_episodes (evaluated on the same held-out validation seeds every time, see
# agents/evaluation.py). Everything else goes to the algorithm's constructor: the keys of
# agents.train.HyperparamBlock, each typed (an unknown key or a wrong type is an error naming it).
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
  # VecNormalize: epsilon 1e-12 (SB3: 1e-8, added to the variance) keeps the probe
  # displacement samples (std 2-6e-5 m, variance 4e-10-4e-9 m^2) at unit scale; clip_reward 100
  # (SB3: 10) keeps the unsafe term -(w_u + steps_left) growing with the steps left after
  # normalisation (return std 7.7-9.4: up to -49), docs/agents-diagnosis.md
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 100.0, epsilon: 1.0e-12, gamma: 0.99}
  # the observation: the env's (none), or with a reference estimator's K_hat and its
  # uncertainty appended (rls, rls_exp, kf, lockin: agents/features.py)
  observe_estimator: none
  # gains_ff agents: with the motion filter's prediction of a motion-compensating reference
  # (predictive_ff, predictive_ff_lockin, adaptive_rls_ff) that follows the agent's actions
  # (a residual agent's: the sums that ran; equal to its residual, one reference per sub-env
  # is both its base and its features; another reference, e.g. predictive_ff's filter under
  # a residual on adaptive_rls, runs beside the base)
  observe_motion: none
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

# PPO that schedules on the paper's RLS estimate (observe_estimator: K_hat and its uncertainty
# appended to the observation), throughput-first on 256 batched envs. learning_rate, gamma,
# gae_lambda, n_epochs, clip_range, ent_coef, log_std_init and net_arch are the best trial
# (0, validation RMSE 0.643 N) of an Optuna study (TPE seeded 0, median pruner; 12 trials of
# 400 000 steps, 6 complete, 6 pruned, 246 s): configs/training/studies/ppo_sched/, from
#   softcontact-train --algo ppo --optimize --n-trials 12 --n-timesteps 400000 --n-evaluations 5
#     --n-startup-trials 4 --seed 0 --set n_envs=256 --set n_steps=64 --set batch_size=2048
#     --set observe_estimator=rls
# n_envs, n_steps, batch_size were fixed for the study; total_timesteps and eval_freq are ours.
ppo_sched:
  algo: ppo
  observe_estimator: rls
  n_envs: 256
  total_timesteps: 409600
  eval_freq: 200
  n_steps: 64
  batch_size: 2048
  learning_rate: 1.8316240381848904e-4
  gamma: 0.980421102798787
  gae_lambda: 0.9898398224152409
  n_epochs: 1
  clip_range: 0.2
  ent_coef: 5.0380727944402004e-5
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.295866316718203}

# PPO from scratch with what predictive_ff schedules on (td3_ffs's inputs: the feed-forward
# action, the motion filter's prediction following the agent's actions, the RLS estimate),
# throughput-first on 256 envs of the batched backend. learning_rate, gamma, gae_lambda,
# n_epochs, clip_range, ent_coef, log_std_init and net_arch are the best trial (8, validation
# RMSE 0.356 N at 409 600 steps) of an Optuna study (TPE seeded 0, median pruner; 10 trials of
# 409 600 steps, 6 complete, 4 pruned, 1 900 s on 2 shared cores; trial 0 was ppo_sched's
# parameters, 0.392 N): configs/training/studies/ppo_ffs/, from
#   softcontact-train --algo ppo --optimize --n-trials 10 --n-timesteps 409600 --n-evaluations 4
#     --n-startup-trials 4 --seed 0 --set n_envs=256 --set n_steps=64 --set batch_size=2048
#     --set action_mode=gains_ff --set observe_motion=predictive_ff --set observe_estimator=rls
# (its --hyperparams: this file at the study's commit, a frozen copy). n_envs, n_steps,
# batch_size were fixed for the study; total_timesteps (1.5x the study's: its curves still
# fell at 409 600) and eval_freq are ours.
ppo_ffs:
  algo: ppo
  action_mode: gains_ff
  observe_motion: predictive_ff
  observe_estimator: rls
  n_envs: 256
  total_timesteps: 614400
  eval_freq: 300
  n_steps: 64
  batch_size: 2048
  learning_rate: 5.573493145296228e-4
  gamma: 0.9915532303587711
  gae_lambda: 0.9957956745464952
  n_epochs: 1
  clip_range: 0.2
  ent_coef: 2.7127325644838573e-6
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.549565077145642}

# ppo_ffs with a second force-error integrator on its feed-forward (agents.integrator): the
# incremental PI law turns any mean of the feed-forward velocity into a constant force error
# (mean(e) = mean(v_ff) / (C K_I)); ppo_ffs's learned feed-forward keeps +0.6 % of its range on
# average on the reduced backend and +1.5 % on the arm, -0.09 / -0.20 N of mean error at the
# full budget (docs/agents.md). v_c = -(C K_I / tau_b) int_{contact} (F_d - F) dt, scaled by the
# gains the agent selects; tau_b = 1 s is ours (added at evaluation to the full-budget ppo_ffs
# seed 0, trained without it, 0.5 / 1 / 2 s gave 0.155 / 0.160 / 0.176 N on random_tissue's
# first 5 test seeds, against 0.175 N without). A negative result, not on a board: trained with
# it (seed 0, default budget) the agent learns to push against it and sits as low as ppo_ffs
# (-0.23 against -0.25 N), since the reward's overshoot term prices the force it would add.
ppo_ffs_i2:
  algo: ppo
  action_mode: gains_ff
  observe_motion: predictive_ff
  observe_estimator: rls
  bias_integrator_s: 1.0
  n_envs: 256
  total_timesteps: 614400
  eval_freq: 300
  n_steps: 64
  batch_size: 2048
  learning_rate: 5.573493145296228e-4
  gamma: 0.9915532303587711
  gae_lambda: 0.9957956745464952
  n_epochs: 1
  clip_range: 0.2
  ent_coef: 2.7127325644838573e-6
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.549565077145642}

# ppo_ffs trained with the robot's loop randomised: at the full budget ppo_ffs times its
# feed-forward to the reduced backend's exact loop (its RMSE on random_tissue goes 0.18 ->
# 0.42 N with a 0.08 s instead of 0.1 s delay, where predictive_ff's goes 0.19 -> 0.14 N;
# docs/agents.md), and the arm's loop is not that loop. 16 groups of 16 rows of the batched
# backend, each with its own draw of the loop delay, the robot's bandwidth and damping and
# the sensor noise for the whole run (agents.vec_env.RandomizedBatchedVecEnv); the motion
# filter and the estimator are told the nominal loop, as on a real robot. Evaluation is on
# the nominal scenario. ppo_ffs's hyperparameters otherwise; the ranges are ours, chosen to
# cover the arm's differences (a stiffer joint loop, one more tick of sensor lag).
ppo_ffs_dr:
  algo: ppo
  action_mode: gains_ff
  observe_motion: predictive_ff
  observe_estimator: rls
  n_envs: 256
  total_timesteps: 614400
  eval_freq: 300
  n_steps: 64
  batch_size: 2048
  learning_rate: 5.573493145296228e-4
  gamma: 0.9915532303587711
  gae_lambda: 0.9957956745464952
  n_epochs: 1
  clip_range: 0.2
  ent_coef: 2.7127325644838573e-6
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.549565077145642}
  domain_randomization:
    robot.total_delay_s: {factor: [0.7, 1.3]}
    robot.natural_frequency_rad_s: {factor: [0.5, 2.0]}
    robot.damping_ratio: {factor: [0.7, 1.2]}
    sensor.noise_std_n: {factor: [0.5, 2.0]}
  domain_randomization_groups: 16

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

# TD3 from scratch with what predictive_ff schedules on: the feed-forward action (gains_ff), the
# motion filter's prediction of the target (observe_motion: predictive_ff, following the
# agent's own actions) and the RLS estimate (observe_estimator). One gradient step per vector
# step (TD3's block: 4): measured on seed 0 (python -m agents.ablation's curve format) the
# validation RMSE fell to 0.36 N by 256 k steps (gradient_steps 4 at 16 envs: 0.35 N at 320 k,
# at 1.7x the time; 2 at 32 envs: 0.94 N at 320 k). Its seeds differ widely: one or two of five
# learn never to touch the tissue. DDPG's small output layer (--set actor_output_init=0.003)
# was tried on all 5 seeds and not kept: last validation RMSE 1.29, 8.63 (unsafe), 0.65, 0.77
# and never touching (5.0 = F_d), where SB3's init gives 0.71, 0.46, never touching, 0.83 and
# 0.48 (seeds 0-4; softcontact-train --algo td3_ffs --seed S [--set actor_output_init=0.003]).
# Not searched by Optuna yet.
td3_ffs:
  algo: td3
  action_mode: gains_ff
  observe_motion: predictive_ff
  observe_estimator: rls
  total_timesteps: 256000
  eval_freq: 4000
  learning_starts: 2000
  batch_size: 256
  buffer_size: 100000
  train_freq: 1
  gradient_steps: 1
  action_noise_std: 0.1

# sb3-contrib: TQC beside SAC/TD3, RecurrentPPO (LSTM policy: the task is partially observed)
tqc:
  total_timesteps: 60000
  learning_starts: 2000
  batch_size: 256
  buffer_size: 100000
  train_freq: 1
  gradient_steps: 4
  tau: 0.005
  top_quantiles_to_drop_per_net: 2

recurrent_ppo:
  policy: MlpLstmPolicy
  n_envs: 64
  total_timesteps: 400000
  n_steps: 64
  batch_size: 512
  n_epochs: 5
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], lstm_hidden_size: 64}

# the off-policy learners with the last 4 observations (a 80 ms history at 50 Hz)
sac_stack4:
  algo: sac
  frame_stack: 4
  total_timesteps: 60000
  learning_starts: 2000
  batch_size: 256
  buffer_size: 100000
  train_freq: 1
  gradient_steps: 4
  tau: 0.005

td3_stack4:
  algo: td3
  frame_stack: 4
  total_timesteps: 60000
  learning_starts: 2000
  batch_size: 256
  buffer_size: 100000
  train_freq: 1
  gradient_steps: 4
  action_noise_std: 0.1

# the feed-forward velocity action (action index 3)
sac_ff:
  algo: sac
  action_mode: gains_ff
  total_timesteps: 60000
  learning_starts: 2000
  batch_size: 256
  buffer_size: 100000
  train_freq: 1
  gradient_steps: 4
  tau: 0.005

# residual agents on the motion-compensating reference (gains_ff) and on the paper's method;
# one reference policy per sub-env: single reduced envs in a DummyVecEnv under
# agents.residual.ResidualVecEnv, the references' RLS estimators stepped as one batch (training
# 1.42x faster than with one estimator per sub-env, 243 s against 345 s for
# residual_sac_predictive_ff's 40000 timesteps on 2 shared cores, the same model bit for bit:
# `python -m agents.residual_timing --algo residual_sac_predictive_ff`); still slower per step
# than the batched backend of the other agents (each reference's motion filter and each
# single env step on their own)
residual_sac_predictive_ff:
  algo: sac
  action_mode: gains_ff
  residual: predictive_ff
  residual_scale: 0.3
  n_envs: 8
  total_timesteps: 40000
  learning_starts: 1000
  batch_size: 256
  buffer_size: 100000
  train_freq: 1
  gradient_steps: 2
  tau: 0.005

# A residual PPO on predictive_ff that observes what its base schedules on (ppo_ffs's inputs:
# the motion filter's prediction of its own base, which follows the sums that ran, and the RLS
# estimate); throughput-first on 256 batched envs, one base per row. With its zeroed output
# layer it starts as predictive_ff bit for bit. residual_scale, learning_rate, gamma,
# gae_lambda, n_epochs, clip_range, ent_coef, log_std_init and net_arch are the best trial (0,
# validation RMSE 0.226 N at 409 600 steps; predictive_ff: 0.2465 N) of an Optuna study (TPE
# seeded 0, median pruner; 12 trials of 409 600 steps, 6 complete, 6 pruned, 987 s on 2 shared
# cores; its trial 0 drew ppo_sched's parameters again, with residual_scale 0.065; every
# complete trial ended at 0.226-0.256 N): configs/training/studies/residual_ppo_predictive_ff/,
# from
#   softcontact-train --algo residual_ppo_predictive_ff --optimize --n-trials 12
#     --n-timesteps 409600 --n-evaluations 4 --n-startup-trials 4 --seed 0 --set n_envs=256
#     --set n_steps=64 --set batch_size=2048
# n_envs, n_steps, batch_size were fixed for the study; total_timesteps and eval_freq are ours
# (ppo_ffs's).
residual_ppo_predictive_ff:
  algo: ppo
  action_mode: gains_ff
  residual: predictive_ff
  residual_scale: 0.06491242543802528
  observe_motion: predictive_ff
  observe_estimator: rls
  n_envs: 256
  total_timesteps: 614400
  eval_freq: 300
  n_steps: 64
  batch_size: 2048
  learning_rate: 1.8316240381848904e-4
  gamma: 0.980421102798787
  gae_lambda: 0.9898398224152409
  n_epochs: 1
  clip_range: 0.2
  ent_coef: 5.0380727944402004e-5
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.295866316718203}

# A residual PPO on the paper's method (adaptive_rls: its gains, no feed-forward) that observes
# what predictive_ff schedules on (ppo_ffs's inputs: the motion filter's prediction, following
# the sums that ran, and the RLS estimate): residual RL on the published controller, which has
# to learn the motion compensation the paper leaves out. One adaptive_rls per row of the
# batched backend (agents.residual.ResidualVecEnv over agents.features.VecMotionFeatures);
# with its zeroed output layer it starts as adaptive_rls bit for bit. learning_rate, gamma,
# gae_lambda, n_epochs, clip_range, ent_coef, log_std_init and net_arch are ppo_ffs's study's
# (same inputs, same action); residual_scale 1: the feed-forward coordinate needs the whole
# range, which adaptive_rls leaves at 0.
residual_ppo_adaptive_rls:
  algo: ppo
  action_mode: gains_ff
  residual: adaptive_rls
  residual_scale: 1.0
  observe_motion: predictive_ff
  observe_estimator: rls
  n_envs: 256
  total_timesteps: 614400
  eval_freq: 300
  n_steps: 64
  batch_size: 2048
  learning_rate: 5.573493145296228e-4
  gamma: 0.9915532303587711
  gae_lambda: 0.9957956745464952
  n_epochs: 1
  clip_range: 0.2
  ent_coef: 2.7127325644838573e-6
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.549565077145642}

residual_sac_adaptive_rls:
  algo: sac
  residual: adaptive_rls
  residual_scale: 0.3
  n_envs: 8
  total_timesteps: 40000
  learning_starts: 1000
  batch_size: 256
  buffer_size: 100000
  train_freq: 1
  gradient_steps: 2
  tau: 0.005

# SAC trained with domain randomisation over what a real setup varies
sac_dr:
  algo: sac
  total_timesteps: 60000
  learning_starts: 2000
  batch_size: 256
  buffer_size: 100000
  train_freq: 1
  gradient_steps: 4
  tau: 0.005
  domain_randomization:
    sensor.noise_std_n: {factor: [0.5, 2.0]}
    sensor.bias_n: {offset: [-0.1, 0.1]}
    robot.total_delay_s: {factor: [0.8, 1.2]}
    robot.natural_frequency_rad_s: {factor: [0.7, 1.3]}
    probe.amplitude_m: {factor: [0.8, 1.2]}
