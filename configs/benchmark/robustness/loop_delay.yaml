# Robustness split (configs/benchmark/default.yaml `robustness`): random_tissue's held-out
# tissues with a loop delay of 0.2 s, twice the nominal robot.total_delay_s of 0.1 s (the
# paper's; RobotConfig's default, which configs/scenarios/random_tissue.yaml keeps), within
# the 0.10-0.25 s of ultrasound-guided loops (issue 27). The control filter's 50 ms group
# delay is part of it, so the explicit command latency grows from 50 to 150 ms. Everything
# else nominal: each episode is its nominal tissue and draw with only the delay changed.
scenarios: [random_tissue]
backends:
  reduced: {seeds: 5}
policies: []  # the parent benchmark's policies and agents run here
scenario_overrides:
  robot.total_delay_s: 0.2
