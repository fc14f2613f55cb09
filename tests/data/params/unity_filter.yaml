# A neutral filter for tests: L(k) = 1 from 0.001 rad/m up, P(k) inactive below 1000 rad/m.
source: trackcal test data (not a calibration)
kind: filter
phase_convention: paper
rails:
  left:  {k_a_rad_per_m: 0.001, k_b_rad_per_m: 0.002, k_c_rad_per_m: 0.003, k_d_rad_per_m: 0.004, k_e_rad_per_m: 0.005,
          gain_1: 1.0, gain_2: 1.0, gain_3: 1.0, phase_cutoff_rad_per_m: 1000.0, phase_slope_m: 0.0, phase_offset_rad: 0.0}
  right: {k_a_rad_per_m: 0.001, k_b_rad_per_m: 0.002, k_c_rad_per_m: 0.003, k_d_rad_per_m: 0.004, k_e_rad_per_m: 0.005,
          gain_1: 1.0, gain_2: 1.0, gain_3: 1.0, phase_cutoff_rad_per_m: 1000.0, phase_slope_m: 0.0, phase_offset_rad: 0.0}
