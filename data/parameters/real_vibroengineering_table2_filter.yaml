# Gain L(k) (eq. 4) and phase correction P(k) (eq. 5) calibrated on a 156.5 m
# stretch of Alicante tram line 1, one block per rail.
source: >-
  Real et al., "Development of a system to obtain vertical track geometry
  measuring axle-box accelerations from in-service trains", Journal of
  Vibroengineering (Universitat Politecnica de Valencia), Table 2.
kind: filter
# a and b as printed are in the paper's DFT convention (forward e^{+i...}).
# In numpy's convention the imposed phase is -(a k + b) for k > k_phi0; the
# toolkit converts internally, and `numpy_convention` below shows the result.
phase_convention: paper
rails:
  right:
    k_a_rad_per_m: 0.040
    k_b_rad_per_m: 0.042
    k_c_rad_per_m: 0.063
    k_d_rad_per_m: 0.251
    k_e_rad_per_m: 0.628
    gain_1: 1.000
    gain_2: 1.300
    gain_3: 0.200
    phase_cutoff_rad_per_m: 2.271
    phase_slope_m: 0.248
    phase_offset_rad: 1.347
  left:
    k_a_rad_per_m: 0.040
    k_b_rad_per_m: 0.042
    k_c_rad_per_m: 0.063
    k_d_rad_per_m: 0.251
    k_e_rad_per_m: 0.419
    gain_1: 1.000
    gain_2: 0.700
    gain_3: 0.500
    phase_cutoff_rad_per_m: 0.251
    phase_slope_m: 0.300
    phase_offset_rad: 1.800
numpy_convention:
  # imposed phase for k > k_phi0 [rad], as numpy.fft.rfft needs it
  right: "-(0.248 k + 1.347)"
  left: "-(0.300 k + 1.800)"
