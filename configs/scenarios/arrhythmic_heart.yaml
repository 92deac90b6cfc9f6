# Beyond the paper: cardiac's beating, breathing surface and tissue, with the heartbeat as
# surgeons meet it. Every reset draws a new beat schedule (softcontact_env.physics.heartbeat):
# - RR intervals with an SD of 5 % of their mean (short-term SDNN of resting adults, about
#   30-50 ms at RR 0.8-1 s: Task Force of the ESC and NASPE, Circulation 93:1043, 1996), with
#   ECGSYN's spectrum (McSharry et al., IEEE TBME 50:289, 2003): an LF (Mayer wave) peak at
#   0.1 Hz and respiratory sinus arrhythmia locked to the breathing, LF/HF = 0.5;
# - premature (ectopic) beats, 6 a minute, each at 65 % of the cycle and followed by a full
#   compensatory pause: frequent ventricular ectopy, a stress test for any periodic model
#   (cf. Tuna et al., MPC under arrhythmia, 2014; Bebek & Cavusoglu, IEEE T-RO 23:468, 2007);
# - breath-to-breath variation of 10 % in duration and 15 % in depth (resting adults: of the
#   order of 0.1-0.3, Tobin et al., Chest 84:202, 1983).
# Each beat keeps cardiac's harmonic shape, time-warped to its own interval.
description: Cardiac with beat-to-beat variability, RSA and ectopic beats, breath-to-breath depth.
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
  rr_sd_fraction: 0.05
  rr_lf_hf_ratio: 0.5
  ectopic_rate_per_min: 6.0
  ectopic_prematurity: 0.35
  respiration_interval_sd_fraction: 0.10
  respiration_depth_sd_fraction: 0.15
task:
  duration_s: 9.0
  path_start_m: [0.004, 0.0]
  path_end_m: [0.075, 0.0]
