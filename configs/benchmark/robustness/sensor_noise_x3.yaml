# Robustness split (configs/benchmark/default.yaml `robustness`): random_tissue's held-out
# tissues with three times the force sensor's white noise: sensor.noise_std_n 0.03 N instead
# of the nominal 0.01 N (SensorConfig's default, which configs/scenarios/random_tissue.yaml
# keeps; of the order of an ATI Mini45 on a 16-bit DAQ). Everything else nominal: each
# episode is its nominal tissue with only the noise's level changed.
scenarios: [random_tissue]
backends:
  reduced: {seeds: 5}
policies: []  # the parent benchmark's policies and agents run here
scenario_overrides:
  sensor.noise_std_n: 0.03
