# Beyond the paper: a beating, breathing surface (heartbeat 1.2 Hz with two harmonics,
# respiration 0.25 Hz), smooth patches, a stiffer substrate and a buried stiff nodule, with
# the non-linear Hunt-Crossley contact law (Hertz + damping).
description: Heartbeat + respiration, smooth patches, a buried nodule, Hunt-Crossley contact.
tissue:
  background_youngs_modulus_pa: 80.0e3
  contact_law: hunt_crossley
  patches:
    - {shape: gaussian, center_m: [0.015, 0.002], size_m: [0.006, 0.008], youngs_modulus_pa: 150.0e3, name: G1}
    - {shape: ellipse, center_m: [0.040, -0.002], size_m: [0.018, 0.012], youngs_modulus_pa: 50.0e3, edge_width_m: 0.004, name: E1}
    - {shape: rectangle, center_m: [0.062, 0.0], size_m: [0.014, 0.020], youngs_modulus_pa: 120.0e3, edge_width_m: 0.004, name: R1}
  layers:
    - {depth_m: 0.012, youngs_modulus_pa: 250.0e3}
  nodules:
    - {center_m: [0.050, 0.0], radius_m: 0.005, depth_m: 0.004, youngs_modulus_pa: 400.0e3, edge_width_m: 0.003}
motion:
  kind: physiological
  cardiac_amplitude_m: 0.4e-3
  cardiac_rate_hz: 1.2
  cardiac_harmonics: [0.4, 0.15]
  respiration_amplitude_m: 0.8e-3
  respiration_rate_hz: 0.25
task:
  duration_s: 9.0
  path_start_m: [0.004, 0.0]
  path_end_m: [0.075, 0.0]
