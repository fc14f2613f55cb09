# (b) Which search should calibrate: TPE, CMA-ES, IPOPT alone, or the hybrid?
#
# Same stretch (the paper's 156.5 m), same window, same budget of Optuna
# trials; five searches, four seeds each:
#   - Optuna alone with TPE, and with CMA-ES (global stage only),
#   - IPOPT alone (CasADi, exact Hessian) from the starting values,
#   - the hybrid (Optuna, then IPOPT from the best trials), with each sampler.
# The seeds give the spread: a search that depends on luck shows wide bars.
#
#   trackcal sweep experiments/optimisers.yaml --jobs 2
#
# Plots: calibration cost, validation error and wall time per search.
name: optimisers
description: TPE vs CMA-ES vs IPOPT alone vs the hybrid, over seeds, on the paper's stretch

runs:
  l1: alicante-l1
rails: [left, right]
calibration: {start_m: 37750, length_m: 156.5}
validation: {start_m: 38300, end_m: 39800}
trials: 150
seeds: [0, 1, 2, 3]

sweep:
  cases:
    - {method: optuna, sampler: tpe}
    - {method: optuna, sampler: cmaes}
    - {method: casadi}
    - {method: hybrid, sampler: tpe}
    - {method: hybrid, sampler: cmaes}

plots:
  metrics: ["cost*", "metric.*.model_misfit_rms_mm", "metric.*.rmse_d1d2_mm", "wall_time_s"]
