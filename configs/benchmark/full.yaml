# The leaderboard with the `full` training budget (configs/training/agents.yaml: 10x the
# default's timesteps, the same number of evaluations): for a night or a Ray cluster
# (`softcontact-bench --config full --agents-dir results/agents-full --ray auto`). Everything
# else as configs/benchmark/default.yaml.
scenarios: [static_cubes, pulsating_membrane, cardiac, random_tissue]
backends:
  reduced: {seeds: 10}
  pybullet: {seeds: 3}
policies: [fixed, adaptive_rls, adaptive_rls_exp, adaptive_kf, adaptive_lockin, adaptive_rls_ff, predictive_ff, predictive_ff_lockin, oracle, clairvoyant]
agents:
  algos: [ppo, ppo_sched, ppo_ffs, ppo_ffs_dr, sac, td3, td3_ffs, tqc, recurrent_ppo, sac_stack4, sac_ff, sac_dr, residual_sac_adaptive_rls, residual_sac_predictive_ff, residual_ppo_predictive_ff, residual_ppo_adaptive_rls]
  seeds: [0, 1, 2, 3, 4]  # the score's runs (default.yaml)
  hyperparams: null  # null: the shipped configs/training/agents.yaml
  overrides: {}
  budget: full
scenario_overrides: {}
stress: stress
robustness: [heart_rate_+30, heart_rate_-30, arrhythmic, loop_delay, sensor_noise_x3]
settle_s: 1.0
