# The paper's experiment 3 (Sec. V-C): a silicone membrane with four patches S5-S8 of
# different stiffness, pulsating at 0.5 Hz. The paper gives neither the moduli nor the
# amplitude; 1 mm keeps the paper's fixed-gain controller safe (no F_max, no contact loss).
description: Membrane with patches S5-S8 pulsating at 0.5 Hz (paper experiment 3).
tissue:
  background_youngs_modulus_pa: 60.0e3
  contact_law: linear
  patches:
    - {shape: ellipse, center_m: [0.012, 0.0], size_m: [0.016, 0.016], youngs_modulus_pa: 90.0e3, edge_width_m: 0.003, name: S5}
    - {shape: ellipse, center_m: [0.032, 0.0], size_m: [0.016, 0.016], youngs_modulus_pa: 160.0e3, edge_width_m: 0.003, name: S6}
    - {shape: ellipse, center_m: [0.052, 0.0], size_m: [0.016, 0.016], youngs_modulus_pa: 40.0e3, edge_width_m: 0.003, name: S7}
    - {shape: ellipse, center_m: [0.072, 0.0], size_m: [0.016, 0.016], youngs_modulus_pa: 200.0e3, edge_width_m: 0.003, name: S8}
motion:
  kind: sinusoid
  amplitude_m: 1.0e-3
  frequency_hz: 0.5
  # a clamped membrane (the paper's phantom): 1 mm at its centre, 0 on its rim; the tool meets
  # 0.37-1 mm along its path. motion.mode_shape=uniform moves the whole surface by 1 mm.
  mode_shape: membrane
  membrane_shape: rectangle
  membrane_center_m: [0.042, 0.0]
  membrane_size_m: [0.1, 0.06]
task:
  duration_s: 9.0
  path_start_m: [0.004, 0.0]
  path_end_m: [0.080, 0.0]
  slide_speed_m_s: 0.01
  slide_delay_s: 1.0
