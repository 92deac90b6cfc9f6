# A smoke run of the whole leaderboard pipeline in about a minute (tests, CI): two scenarios,
# short episodes, one tiny PPO agent. Its numbers mean nothing.
scenarios: [static_cubes, random_tissue]
backends:
  reduced: {seeds: 2}
  pybullet: {seeds: 1}
policies: [fixed, adaptive_rls, oracle, clairvoyant]
agents:
  algos: [ppo]
  seeds: [0]
  hyperparams: null
  overrides: {total_timesteps: 1024, n_envs: 8, eval_freq: 64, n_eval_episodes: 2}
scenario_overrides: {task.duration_s: 2.0}
settle_s: 0.5
