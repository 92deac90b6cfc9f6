# The leaderboard's two-pass track (`make benchmark` runs it after the default one:
# docs/leaderboard/two_pass.md): the two-pass protocol (docs/two_pass.md), pass 1 slides along
# the path and back, unscored, pass 2 is scored as a single pass. The shipped scenarios on both
# backends; random_tissue's episodes use its held-out test seeds, as in default.yaml.
scenarios: [static_cubes, pulsating_membrane, cardiac, random_tissue]
# few seeds, so that the track stays cheap (make benchmark: at most 30 min on 2 cores, the
# default benchmark ~27.5 of them). Measured on 2026-12-24 on the shared 2-core machine (a
# training job on the same cores; `/usr/bin/time -v softcontact-bench --config two_pass`):
# - these settings: 316 s of CPU, 5:12 wall; the report alone (--resume) 68 s of CPU, most of
#   it the trace figure's 16 arm episodes, run again one after the other in the main process,
#   so about 3.2 min wall on a quiet machine (68 s, then the other 248 s on two cores);
# - with adaptive_lockin and predictive_ff_lockin too: 370 s of CPU, 6:08 wall (about 3.7 min
#   quiet); reduced 10 and pybullet 3 seeds, before mapped_ff's map fit got 2-3x cheaper: 773
#   s of CPU, 14:20 wall.
# A two-pass episode is 1 560 steps (static_cubes), all of them on the batched loop at N = 1:
# 0.82 ms a step on the reduced backend, 1.47 ms on the arm, against 0.24 and 0.89 ms on the
# compiled one-pass step; mapped_ff's are the dearest (a quarter of the episodes' time here)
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
# patches; at 5 mm/s it spans 2 mm, and the map finds all 6 of their edges
scenario_overrides: {task.passes: 2, task.first_pass_speed_m_s: 0.005}
# the score's 0 is the paper's method, adaptive_rls, not fixed gains: their safety here hangs
# on the pulsation's phase when pass 1 crosses pulsating_membrane's soft -> stiff edge at 64 mm.
# With a 20 mm/s return (the protocol's first default) they over-force there on every seed
# (softcontact-eval --policy fixed --scenario pulsating_membrane --seeds 1 --set task.passes=2
# --set task.first_pass_speed_m_s=0.005 --set task.return_speed_m_s=0.02: unsafe), so their
# RMSE cannot anchor a score; with today's 10 mm/s they pass (8.2 N over F_d at most, seeds
# 0-9). 100 is clairvoyant on pass 2
score_low: adaptive_rls
stress: null
robustness: []
settle_s: 1.0
