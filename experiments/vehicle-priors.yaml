# (c) How sensitive is the validated profile to the priors on k1 and c2?
#
# The track stiffness k1 and the primary damping c2 of the quarter-bogie are
# uncertain (Table 3 states 1.55e7 N/m and 30000 N s/m) and, by the numbers
# in the technical notes, weakly identifiable: |H1| stays within 0.96-1.03 in
# the band. This sweep puts a prior (20 % standard deviation) on each, centred
# at half, once and twice the stated value, calibrates both rails (the
# default model variant, whose free parameters include k1 and c2), and
# validates on the 1500 m window. If the profile
# barely moves while the calibrated k1 and c2 follow their priors, the data
# cannot tell them apart and the prior decides.
#
#   trackcal sweep experiments/vehicle-priors.yaml --jobs 2
#
# Plots: validation error and the calibrated k1, c2 against each prior centre.
name: vehicle-priors
description: sensitivity of the validated profile to the priors on k1 and c2

runs:
  l1: alicante-l1
rails: [left, right]
calibration: {start_m: 37750, length_m: 156.5}
validation: {start_m: 38300, end_m: 39800}
method: hybrid
sampler: cmaes
trials: 100
seeds: [0, 1]

# the default model variant (sensor) fits k1 and c2 with its sensor parameters
priors:
  k1_N_per_m: {mean: 1.55e+7, relative_sd: 0.2}
  c2_N_s_per_m: {mean: 30000, relative_sd: 0.2}

sweep:
  grid:
    priors.k1_N_per_m.mean: [7.75e+6, 1.55e+7, 3.1e+7]
    priors.c2_N_s_per_m.mean: [15000, 30000, 60000]

plots:
  metrics: ["metric.*.rmse_d1_mm", "metric.*.rmse_d1d2_mm", "metric.*.model_misfit_rms_mm",
            "param.*.k1_N_per_m", "param.*.c2_N_s_per_m", "cost*"]
