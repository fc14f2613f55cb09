# (a) How long must the calibration stretch be?
#
# The paper calibrates on 156.5 m. Eleven filter parameters fitted on a short
# stretch can fit it and fail elsewhere, so this sweep calibrates both rails
# on stretches of 25 to 400 m (all starting at milepost 37750) and validates
# every result on the same 1500 m window (38300-39800 m), which no stretch
# overlaps. Three realisations of the default line (the shipped run and two
# fresh simulations with other seeds: other irregularity, sensor noise and
# GPS) show how much of the answer is luck of the track.
#
#   trackcal sweep experiments/stretch-length.yaml --jobs 2
#
# Plots: validation error (and calibration cost) against stretch length; the
# realisations are pooled into the error bars.
name: stretch-length
description: validation error over a fixed 1500 m window against the length of the calibration stretch (25-400 m)

runs:
  l1: alicante-l1                                   # the shipped default line
  l1-b: {simulate: {base: alicante-l1, seed: 2}}    # same line and vehicle, another realisation
  l1-c: {simulate: {base: alicante-l1, seed: 3}}

rails: [left, right]
calibration: {run: l1, start_m: 37750, length_m: 156.5}
validation: {start_m: 38300, end_m: 39800}          # runs: default = the calibration run
method: hybrid
sampler: cmaes
trials: 100
seed: 0

sweep:
  grid:
    calibration.length_m: [25, 50, 100, 200, 400]
    calibration.run: [l1, l1-b, l1-c]

plots:   # the calibrated model's misfit on the window, and the processed profile against the trolley
  metrics: ["metric.*.model_misfit_rms_mm", "metric.*.rmse_d1_mm", "metric.*.rmse_d1d2_mm", "metric.*.r_d1d2", "cost*"]
  pool: [calibration.run]
