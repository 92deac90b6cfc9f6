# Procedural tissue: at every reset the patches, their moduli and edges, an optional stiffer
# substrate and buried nodule, and the motion kind are drawn from the environment's seed.
# Train on seeds in random_tissue.train_seeds; report on the held-out random_tissue.test_seeds.
description: Procedural patches, layers and motion drawn from the seed (train/test seed split).
tissue:
  contact_law: linear
motion:
  kind: static
  amplitude_m: 0.8e-3
  cardiac_amplitude_m: 0.3e-3
  respiration_amplitude_m: 0.6e-3
  rate_jitter: 0.15
  amplitude_jitter: 0.3
random_tissue:
  num_patches: [2, 6]
  youngs_modulus_range_pa: [40.0e3, 250.0e3]
  train_seeds: [0, 10000]
  test_seeds: [1000000, 1000100]
task:
  duration_s: 9.0
  path_start_m: [0.004, 0.0]
  path_end_m: [0.076, 0.0]
