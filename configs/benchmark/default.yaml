# The leaderboard (`make benchmark`, `softcontact-bench`): every policy x scenario x seed, on
# both backends. Episode seeds are 0..seeds-1, except random_tissue, whose episodes use its
# held-out test seeds (the agents train on its train seeds).
scenarios: [static_cubes, pulsating_membrane, cardiac, random_tissue]
backends:
  reduced: {seeds: 10}
  pybullet: {seeds: 3}
# the classical policies of baselines.policies; oracle and clairvoyant are privileged (shown,
# not ranked); fixed and clairvoyant define the normalised score's 0 and 100
policies: [fixed, adaptive_rls, adaptive_rls_exp, adaptive_kf, adaptive_lockin, adaptive_rls_ff, predictive_ff, predictive_ff_lockin, oracle, clairvoyant]
# learned gain-scheduling agents, trained by softcontact-train when their run folder is missing;
# an agent's runs in the score's interval are its training seeds: 5 (the report marks fewer)
agents:
  algos: [ppo, ppo_sched, ppo_ffs, td3, residual_ppo_adaptive_rls, residual_ppo_predictive_ff]
  seeds: [0, 1, 2, 3, 4]
  hyperparams: null  # null: the shipped configs/training/agents.yaml
  overrides: {}
# dotted scenario keys applied to every evaluation episode (none: the shipped scenarios)
scenario_overrides: {}
# every policy and agent also runs the stress setting (wider motion than training's): its
# unsafe episodes are a column of the leaderboard (configs/benchmark/stress.yaml)
stress: stress
# held-out robustness splits (configs/benchmark/robustness/<name>.yaml): random_tissue's test
# tissues with one setting moved, on fewer seeds (5, reduced backend); every policy and
# agent is scored there and compared with its nominal score on the same seeds (the Robustness
# table of LEADERBOARD.md)
robustness: [heart_rate_+30, heart_rate_-30, arrhythmic, loop_delay, sensor_noise_x3]
# RMSE and time in band are measured from first contact + settle_s
settle_s: 1.0
