# The agents' ablation table (README, "Why the agents did not learn"): `python -m agents.ablation`
# trains `agent` with each variant's overrides (softcontact-train --set KEY=VALUE, dotted keys
# of configs/training/agents.yaml) on every training seed at `budget`, and reports each
# variant's validation force RMSE curve over the seeds (mean and 95 % bootstrap interval).
# Variants are cumulative only where their `set` says so: each lists every override it uses.
agent: ppo
budget: default
seeds: [0, 1, 2, 3, 4]
variants:
  - name: SB3's VecNormalize defaults (epsilon 1e-8, clip_reward 10)
    set: {normalize.epsilon: 1.0e-8, normalize.clip_reward: 10.0}
  - name: shipped (epsilon 1e-12, clip_reward 100)
    set: {}
  - name: small initial exploration (log_std_init -1)
    set: {policy_kwargs.log_std_init: -1.0}
  - name: K_hat observed (observe_estimator rls)
    set: {observe_estimator: rls}
  - name: 256 envs, batch 2048, K_hat observed, log_std_init -1
    set: {n_envs: 256, n_steps: 64, batch_size: 2048, eval_freq: 250, observe_estimator: rls, policy_kwargs.log_std_init: -1.0}
