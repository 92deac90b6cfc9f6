# The paper's experiments 1-2 (Sec. V-A/B): four silicone cubes of different stiffness in
# series, sharp edges between them, static surface; the tool slides straight across all four.
# The paper does not list the cubes' moduli; these span a 4x range of stiffness
# (tool stiffness K = 2 R E / (1 - nu^2) = 0.016 m x E: 800-3200 N/m).
description: Four cubes of different stiffness in series, static (paper experiments 1-2).
tissue:
  background_youngs_modulus_pa: 50.0e3
  contact_law: linear
  patches:
    - {shape: rectangle, center_m: [0.010, 0.0], size_m: [0.020, 0.040], youngs_modulus_pa: 50.0e3, name: C1}
    - {shape: rectangle, center_m: [0.030, 0.0], size_m: [0.020, 0.040], youngs_modulus_pa: 100.0e3, name: C2}
    - {shape: rectangle, center_m: [0.050, 0.0], size_m: [0.020, 0.040], youngs_modulus_pa: 200.0e3, name: C3}
    - {shape: rectangle, center_m: [0.070, 0.0], size_m: [0.020, 0.040], youngs_modulus_pa: 75.0e3, name: C4}
motion:
  kind: static
task:
  duration_s: 9.0
  path_start_m: [0.005, 0.0]
  path_end_m: [0.075, 0.0]
  slide_speed_m_s: 0.01
  slide_delay_s: 1.0
