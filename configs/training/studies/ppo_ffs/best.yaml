# The best trial of an Optuna study (softcontact-train --optimize): the `ppo` block
# of configs/training/agents.yaml, complete (the default block merged in): paste it over
# that block, or train it as is: softcontact-train --algo ppo --hyperparams best.yaml
# study: 10 trials (6 complete, 4 pruned; n_trials=10), n_timesteps=409600 per trial, n_evaluations=4, seed=0
# sampler: TPESampler(n_startup_trials=4, seed=0, multivariate=True); pruner: MedianPruner(n_startup_trials=4, n_warmup_steps=2)
# wall time: 1895 s over the trials (1900 s in the last session)
# best: trial 8, mean validation force RMSE 0.3556 N (objective -0.355601 = -RMSE at its last evaluation)
# sampled: clip_range, ent_coef, gae_lambda, gamma, learning_rate, n_epochs, policy_kwargs.log_std_init, policy_kwargs.net_arch
# total_timesteps, eval_freq: the block's, not the study's
# command: softcontact-train --algo ppo --hyperparams /tmp/work/agents_study.yaml --optimize --n-trials 10 --n-timesteps 409600 --n-evaluations 4 --n-startup-trials 4 --seed 0 --set n_envs=256 --set n_steps=64 --set batch_size=2048 --set action_mode=gains_ff --set observe_motion=predictive_ff --set observe_estimator=rls --study-out results/optimize/ppo_ffs
ppo:
  scenario: random_tissue
  action_mode: gains_ff
  n_envs: 256
  total_timesteps: 400000
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 100.0,
    gamma: 0.99, epsilon: 1.0e-12}
  eval_freq: 1000
  n_eval_episodes: 8
  observe_estimator: rls
  observe_motion: predictive_ff
  policy: MlpPolicy
  learning_rate: 0.0005573493145296228
  gamma: 0.9915532303587711
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.549565077145642
  batch_size: 2048
  ent_coef: 2.7127325644838573e-06
  n_steps: 64
  n_epochs: 1
  gae_lambda: 0.9957956745464952
  clip_range: 0.2
