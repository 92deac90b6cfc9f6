# The best trial of an Optuna study (softcontact-train --optimize): the `ppo` block
# of configs/training/agents.yaml, complete (the default block merged in): paste it over
# that block, or train it as is: softcontact-train --algo ppo --hyperparams best.yaml
# study: 12 trials (6 complete, 6 pruned; n_trials=12), n_timesteps=400000 per trial, n_evaluations=5, seed=0
# sampler: TPESampler(n_startup_trials=4, seed=0, multivariate=True); pruner: MedianPruner(n_startup_trials=4, n_warmup_steps=2)
# wall time: 246 s over the trials (249 s in the last session)
# best: trial 0, mean validation force RMSE 0.6432 N (objective -0.643152 = -RMSE at its last evaluation)
# sampled: clip_range, ent_coef, gae_lambda, gamma, learning_rate, n_epochs, policy_kwargs.log_std_init, policy_kwargs.net_arch
# total_timesteps, eval_freq: the block's, not the study's
# command: softcontact-train --algo ppo --optimize --n-trials 12 --n-timesteps 400000 --n-evaluations 5 --n-startup-trials 4 --seed 0 --set n_envs=256 --set n_steps=64 --set batch_size=2048 --set observe_estimator=rls --study-out /tmp/study/ppo-rls
ppo:
  scenario: random_tissue
  action_mode: gains
  n_envs: 256
  total_timesteps: 400000
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 100.0,
    gamma: 0.99, epsilon: 1.0e-12}
  eval_freq: 1000
  n_eval_episodes: 8
  observe_estimator: rls
  observe_motion: none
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
