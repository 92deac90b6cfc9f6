# Stress motion (run by `make benchmark` through default.yaml's `stress: stress`): random_tissue's
# held-out tissues with motion drawn from wider ranges than the agents train on
# (configs/scenarios/random_tissue.yaml: heartbeat 0.3 mm at 1.2 Hz +/- 15 %, respiration
# 0.6 mm, pulsation 0.8 mm at 0.5 Hz). Here: a faster heartbeat (1.6 Hz +/- 25 %, i.e. 72-120
# bpm) of 0.45 mm, twice the respiration depth (1.2 mm), a 1.2 mm pulsation at 0.8 Hz, and no
# static surfaces. Every policy's and agent's unsafe episodes on it (over-force, contact loss
# longer than the timeout, divergence) are a column of the leaderboard; it is never scored.
scenarios: [random_tissue]
backends:
  reduced: {seeds: 10}
  pybullet: {seeds: 3}
policies: []  # the parent benchmark's policies and agents run here
scenario_overrides:
  random_tissue.motion_kinds: [physiological, sinusoid]
  motion.cardiac_rate_hz: 1.6
  motion.cardiac_amplitude_m: 0.45e-3
  motion.respiration_amplitude_m: 1.2e-3
  motion.amplitude_m: 1.2e-3
  motion.frequency_hz: 0.8
  motion.rate_jitter: 0.25
