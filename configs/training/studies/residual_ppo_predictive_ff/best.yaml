# The best trial of an Optuna study (softcontact-train --optimize): the `residual_ppo_predictive_ff` block
# of configs/training/agents.yaml, complete (the default block merged in): paste it over
# that block, or train it as is: softcontact-train --algo residual_ppo_predictive_ff --hyperparams best.yaml
# study: 12 trials (6 complete, 6 pruned; n_trials=12), n_timesteps=409600 per trial, n_evaluations=4, seed=0
# sampler: TPESampler(n_startup_trials=4, seed=0, multivariate=True); pruner: MedianPruner(n_startup_trials=4, n_warmup_steps=2)
# wall time: 981 s over the trials (987 s in the last session)
# best: trial 0, mean validation force RMSE 0.2261 N (objective -0.226127 = -RMSE at its last evaluation)
# sampled: clip_range, ent_coef, gae_lambda, gamma, learning_rate, n_epochs, policy_kwargs.log_std_init, policy_kwargs.net_arch, residual_scale
# total_timesteps, eval_freq: the block's, not the study's
# command: softcontact-train --algo residual_ppo_predictive_ff --optimize --n-trials 12 --n-timesteps 409600 --n-evaluations 4 --n-startup-trials 4 --seed 0 --set n_envs=256 --set n_steps=64 --set batch_size=2048 --study-out results/optimize/residual_ppo_predictive_ff
residual_ppo_predictive_ff:
  algo: ppo
  scenario: random_tissue
  action_mode: gains_ff
  n_envs: 256
  total_timesteps: 614400
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 100.0,
    gamma: 0.99, epsilon: 1.0e-12}
  eval_freq: 300
  n_eval_episodes: 8
  residual: predictive_ff
  residual_scale: 0.06491242543802528
  observe_estimator: rls
  observe_motion: predictive_ff
  policy: MlpPolicy
  learning_rate: 0.00018316240381848904
  gamma: 0.980421102798787
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.295866316718203
  batch_size: 2048
  ent_coef: 5.0380727944402004e-05
  n_steps: 64
  n_epochs: 1
  gae_lambda: 0.9898398224152409
  clip_range: 0.2
