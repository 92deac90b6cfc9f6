# Robustness split (configs/benchmark/default.yaml `robustness`): random_tissue's held-out
# tissues, every one with its physiological motion (heartbeat 0.3 mm at 1.2 Hz, respiration
# 0.6 mm at 0.25 Hz, +/- 15 % rate and 30 % amplitude jitter: configs/scenarios/
# random_tissue.yaml and MotionConfig's defaults) made irregular with the beat-to-beat options
# of configs/scenarios/arrhythmic_heart.yaml (sources there): RR intervals with an SD of 5 %
# and LF/HF 0.5, 6 ectopic beats a minute at 65 % of the cycle with a compensatory pause,
# breath-to-breath SD of 10 % in duration and 15 % in depth. The motion kind is physiological
# on every seed, where random_tissue draws static, sinusoid or physiological: the drop from
# the nominal (the same seeds, random_tissue's own mix) counts that change of mix too.
scenarios: [random_tissue]
backends:
  reduced: {seeds: 5}
policies: []  # the parent benchmark's policies and agents run here
scenario_overrides:
  random_tissue.motion_kinds: [physiological]
  motion.rr_sd_fraction: 0.05
  motion.rr_lf_hf_ratio: 0.5
  motion.ectopic_rate_per_min: 6.0
  motion.ectopic_prematurity: 0.35
  motion.respiration_interval_sd_fraction: 0.10
  motion.respiration_depth_sd_fraction: 0.15
