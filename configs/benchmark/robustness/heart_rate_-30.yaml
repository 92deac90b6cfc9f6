# Robustness split (configs/benchmark/default.yaml `robustness`): random_tissue's held-out
# tissues with the heart rate 30 % below the nominal. configs/scenarios/random_tissue.yaml
# leaves both rates at MotionConfig's defaults (softcontact_env/config/schema.py): the
# heartbeat's cardiac_rate_hz 1.2 Hz (72 bpm) and the sinusoid's frequency_hz 0.5 Hz, each
# jittered by +/- 15 % at every reset (its rate_jitter). Here both x0.7: 0.84 Hz (50 bpm) and
# 0.35 Hz; the respiration, the amplitudes, the jitter and the mix of motion kinds stay
# nominal, so each episode is its nominal tissue and draw with only the rate changed. Scored
# on these seeds (the first of random_tissue's test seeds) against the same seeds' nominal.
scenarios: [random_tissue]
backends:
  reduced: {seeds: 5}
policies: []  # the parent benchmark's policies and agents run here
scenario_overrides:
  motion.cardiac_rate_hz: 0.84
  motion.frequency_hz: 0.35
