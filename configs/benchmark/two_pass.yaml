# The leaderboard's two-pass track (`make benchmark` runs it after the default one:
# docs/leaderboard/two_pass.md): the two-pass protocol (docs/two_pass.md), pass 1 slides along
# the path and back, unscored, pass 2 is scored as a single pass. The shipped scenarios on both
# backends; random_tissue's episodes use its held-out test seeds, as in default.yaml.
scenarios: [static_cubes, pulsating_membrane, cardiac, random_tissue]
# few seeds, so that the track stays cheap (make benchmark: at most 30 min on 2 cores, the
# default benchmark ~27.5 of them). Measured on 2026-12-24 on this 2-core machine with
# `/usr/bin/time -v softcontact-bench --config two_pass` (the training job that shared the
# cores ended as it began):
# - these settings: 2:56 wall, 282 s of CPU; 206 s of it the 60 episodes (`wall_s` of
#   episodes.csv, 90 s of it mapped_ff's 12), then the report alone (--resume: 1:12 wall,
#   73 s of CPU), most of it the trace figure's 16 arm episodes run again one after the other;
# - with adaptive_lockin and predictive_ff_lockin too: 370 s of CPU (6:08 wall with the
#   training job on the cores), about 3.7 min on quiet cores; reduced 10 and pybullet 3 seeds,
#   before mapped_ff's map fit got 2-3x cheaper: 773 s of CPU, 14:20 wall shared.
# A two-pass episode is 1 560 steps (static_cubes), all of them on the batched loop at N = 1:
# 0.82 ms a step on the reduced backend, 1.47 ms on the arm, against 0.24 and 0.89 ms on the
# compiled one-pass step
backends:
  reduced: {seeds: 2}
  pybullet: {seeds: 1}
# the references that know nothing of the protocol, and mapped_ff, which palpates on pass 1 and
# tracks with the stiffness map it fitted on pass 2; clairvoyant (pass 2's 100) is privileged.
# adaptive_lockin (mapped_ff's pass-1 loop) and predictive_ff_lockin (mapped_ff without its
# map) are left out for time: add them with --set 'policies=[...]'
policies: [fixed, adaptive_rls, predictive_ff, mapped_ff, clairvoyant]
agents: {algos: [], seeds: []}
# pass 1 at 5 mm/s, half the 10 mm/s of pass 2: a slower first pass maps better. The lock-in's
# window is 0.4 s: at 10 mm/s it spans 4 mm of path, as wide as pulsating_membrane's 4 mm
# patches; at 5 mm/s it spans 2 mm, and the map finds all 6 of their edges (softcontact-eval
# --policy mapped_ff --scenario pulsating_membrane --seeds 2 --set task.passes=2 --set
# task.first_pass_speed_m_s=0.01: 5 edges, 1.01 and 0.56 N; at 0.005: 6 edges, 0.33 N)
scenario_overrides: {task.passes: 2, task.first_pass_speed_m_s: 0.005}
# the score's 0 is the paper's method, adaptive_rls, not fixed gains: their safety here hangs
# on the pulsation's phase when pass 1 crosses pulsating_membrane's soft -> stiff edge at 64 mm.
# With a 20 mm/s return (the protocol's first default) they over-force there on every seed
# (softcontact-eval --policy fixed --scenario pulsating_membrane --seeds 1 --set task.passes=2
# --set task.first_pass_speed_m_s=0.005 --set task.return_speed_m_s=0.02: unsafe), so their
# RMSE cannot anchor a score (adaptive_rls was unsafe there too, on 2 of seeds 0-5); with
# today's 10 mm/s both pass on seeds 0-9 (fixed: 8.2 N over F_d at most). 100 is clairvoyant
# on pass 2
score_low: adaptive_rls
stress: null
robustness: []
settle_s: 1.0
