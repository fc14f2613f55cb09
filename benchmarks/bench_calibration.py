"""Benchmark of the calibration (prints; not a timed test).

Run: ``.venv/bin/python benchmarks/bench_calibration.py [--quick]``

Prints, measured in this one run on the same simulated data:

1. forward-model evaluations per second, numpy and CasADi;
2. objective-plus-gradient evaluations per second for the misfit forms
   (Parseval, spatial with the QR-reduced partial inverse DFT, and the plain
   dense partial inverse DFT for comparison), IPOPT iterations and time;
3. a two-rail calibration by the hybrid (Optuna + IPOPT) beside the plain
   scipy baseline (differential evolution, then Nelder-Mead) given the same
   global budget, and the baseline's budget needed to reach the hybrid's
   validation error; wall times, validation errors and ratios;
4. where the global stage spends its time (why no pruner);
5. the model variants and the window choice: calibration, hold-out and
   validation errors on truths that are not the fitted model;
6. identifiability of k1, c2 and the resolution of kA, kB, kC.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from trackcal.calib.baseline import scipy_baseline  # noqa: E402
from trackcal.calib.error_measure import ErrorMeasure  # noqa: E402
from trackcal.calib.generalisation import holdout_errors, validation_errors  # noqa: E402
from trackcal.calib.identifiability import analyse, band_resolution  # noqa: E402
from trackcal.calib.objective import build_objective  # noqa: E402
from trackcal.calib.optimise import calibrate, global_search, local_search  # noqa: E402
from trackcal.calib.parameterisation import Prior  # noqa: E402
from trackcal.calib.problem import CalibrationProblem  # noqa: E402
from trackcal.calib.synthetic import simulate_run  # noqa: E402
from trackcal.io.paramfile import start_values, table2_filters  # noqa: E402
from trackcal.model.ops import casadi_ops  # noqa: E402
from trackcal.io.paramfile import table3_vehicle

STRETCH = (300.0, 456.5)
VALIDATION = [(600.0, 756.5), (850.0, 1006.5), (1100.0, 1256.5)]
RAILS = ("right", "left")  # right first: the order of the printed figures


def speed_profile(s):
    return 12.0 + 3.0 * np.sin(2 * np.pi * s / 1400.0)


def make_run(order: int, seed: int):
    return simulate_run(
        length_m=1400.0,
        speed_m_per_s=speed_profile,
        seed=seed,
        sensor_order=order,
        sensor_corner_hz=0.5 if order == 1 else 0.4,
        position_offset_m=1.0,
        vehicle=table3_vehicle(),
    )


def problems(run, variant, **options):
    return {
        rail: CalibrationProblem.from_arrays(
            run.milepost_m,
            run.displacement_m[rail],
            run.trolley_z_m[rail],
            run.speed_m_per_s,
            rail=rail,
            stretch_m=STRETCH,
            variant=variant,
            **{**options, "initial": start_values(variant, rail, options.get("initial"))},
        )
        for rail in RAILS
    }


def mean_validation(ps, result) -> float:
    errors = []
    for rail in RAILS:
        errors += list(validation_errors(ps[rail], result[rail].values, VALIDATION).values())
    return float(np.sqrt(np.mean(np.square(errors))))


def rate(function, seconds: float = 0.5) -> float:
    count, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        function()
        count += 1
    return count / (time.perf_counter() - start)


def section(title: str) -> None:
    print()
    print(title)
    print("-" * len(title))


def bench_evaluations(run) -> None:
    import casadi as ca

    section("1-2. evaluations per second (right rail, 156.5 m stretch, 0.25 m grid)")
    for variant in ("paper", "sensor"):
        for margin, label in ((0.0, "parseval (window = stretch)"), (100.0, "spatial, 100 m context, QR")):
            p = problems(run, variant, window_margin_m=margin)["right"]
            u = p.parameterisation.from_values({})
            values = p.parameterisation.to_values(u)
            forward_numpy = rate(lambda: p.model_spectrum_parts(values))
            x = ca.SX.sym("u", u.size)
            sym = p.model_spectrum_parts(p.parameterisation.to_values(x, casadi_ops()), casadi_ops())
            forward_function = ca.Function("forward", [x], [ca.vertcat(*sym)])
            forward_casadi = rate(lambda: forward_function(u))
            tic = time.perf_counter()
            objective = build_objective(p)
            cg = objective.cost_and_gradient
            build = time.perf_counter() - tic
            objective_gradient = rate(lambda: cg(u))
            measure = ErrorMeasure(p)
            numpy_cost = rate(lambda: measure.cost(u))
            tic = time.perf_counter()
            local = local_search(objective, [u])
            solve = time.perf_counter() - tic
            print(
                f"{variant:6s} {label:30s} bins {p.wavenumber_rad_per_m.size:4d}  "
                f"forward numpy {forward_numpy:8.0f}/s  "
                f"CasADi {forward_casadi:8.0f}/s  objective+gradient CasADi {objective_gradient:7.0f}/s "
                f"({1e3 / objective_gradient:.3f} ms)  objective numpy {numpy_cost:7.0f}/s  build {build:.2f} s  "
                f"IPOPT {local.per_start[0]['iterations']} it {solve:.3f} s (incl. set-up)"
            )
    # the dense partial inverse DFT without the QR reduction, for comparison
    p = problems(run, "paper", window_margin_m=100.0)["right"]
    a = p.synthesis_matrix() * (1000.0 / math.sqrt(p.misfit_sample_count))
    u = p.parameterisation.from_values({})
    x = ca.SX.sym("u", u.size)
    measure = ErrorMeasure(p)
    e_re, e_im = measure.spectrum_error_parts(x, casadi_ops())
    parts = ca.Function("parts", [x], [ca.vertcat(e_re, e_im)])
    xm = ca.MX.sym("u", u.size)
    f = ca.sumsqr(ca.mtimes(ca.DM(a), parts(xm)))
    dense = ca.Function("dense", [xm], [f, ca.gradient(f, xm)])
    print(
        f"paper  dense A ({a.shape[0]}x{a.shape[1]}), no QR, MX    objective+gradient {rate(lambda: dense(u)):7.0f}/s "
        f"(R factor is {p.synthesis.shape[0]}x{p.synthesis.shape[1]}, same cost to 1e-12: "
        f"{abs(float(dense(u)[0]) - measure.cost(u)) / measure.cost(u):.1e})"
    )


def bench_two_rails(run, quick: bool) -> None:
    section("3. two-rail calibration: hybrid against the scipy baseline (same data, validation on 3 windows x 2 rails)")
    for variant in ("sensor", "paper"):
        ps = problems(run, variant)
        start = {rail: ErrorMeasure(p).misfit_rms_mm() for rail, p in ps.items()}
        calibrate(ps["right"], method="casadi", seed=0, local_starts=1)  # warm-up: imports, first solver
        timings = {}
        for method in ("hybrid", "casadi"):
            tic = time.perf_counter()
            result = calibrate(ps, method=method, seed=0)
            timings[method] = (time.perf_counter() - tic, result, mean_validation(ps, result))
            stage = result["right"].stages
            detail = f"CMA-ES {stage['global']['trials']} trials + " if "global" in stage else ""
            print(
                f"{variant}: {method} ({detail}IPOPT from {stage['local']['starts']} "
                f"starts) {timings[method][0]:.2f} s wall, "
                f"{result.evaluations} evaluations, calibration misfit "
                f"{', '.join(f'{r} {result[r].misfit_rms_mm:.3f}' for r in RAILS)} mm "
                f"(start {', '.join(f'{r} {start[r]:.3f}' for r in RAILS)}), validation RMS {timings[method][2]:.3f} mm"
            )
        hybrid_time, hybrid, hybrid_validation = timings["hybrid"]
        budgets = [100, 200, 400, 800] if quick else [50, 100, 200, 400, 800, 1600, 3200]
        reached = None
        for budget in budgets:
            tic = time.perf_counter()
            base = {rail: scipy_baseline(p, budget=budget, seed=0, nelder_mead_budget=budget) for rail, p in ps.items()}
            base_time = time.perf_counter() - tic
            base_validation = float(
                np.sqrt(
                    np.mean(
                        [
                            e**2
                            for rail in RAILS
                            for e in validation_errors(ps[rail], base[rail].values, VALIDATION).values()
                        ]
                    )
                )
            )
            evaluations = sum(r.evaluations for r in base.values())
            marker = ""
            if reached is None and base_validation <= hybrid_validation * 1.001:
                reached = (budget, base_time, evaluations)
                marker = "  <- first to reach the hybrid's validation error"
            print(
                f"  scipy DE {budget} + Nelder-Mead {budget} per rail: "
                f"{base_time:.2f} s, {evaluations} evaluations, calibration "
                f"misfit {', '.join(f'{r} {base[r].misfit_rms_mm:.3f}' for r in RAILS)} mm, "
                f"validation RMS {base_validation:.3f} mm{marker}"
            )
        if reached is None:
            print(f"  baseline never reached the hybrid's validation error within {budgets[-1]} evaluations per stage")
        else:
            ratio = reached[1] / hybrid_time
            print(
                f"  => to equal validation error the baseline took {ratio:.2f}x the hybrid's wall time and "
                f"{reached[2] / hybrid.evaluations:.1f}x its evaluations "
                f"({reached[1] / timings['casadi'][0]:.2f}x the time of IPOPT alone); "
                f"target (hybrid >= 10x faster): {'met' if ratio >= 10 else 'NOT met'}; two-rail hybrid under 10 s: "
                f"{'met' if hybrid_time < 10 else 'NOT met'}"
            )


def bench_global_stage(run) -> None:
    section("4. global stage: where the time goes (pruning pays only where the objective dominates)")
    p = problems(run, "paper")["right"]
    objective = build_objective(p)
    for sampler in ("cmaes", "tpe"):
        outcome = global_search(p, objective, trials=300, seed=0, sampler=sampler)
        share = outcome.objective_time_s / outcome.wall_time_s
        print(
            f"{sampler:5s}: 300 trials {outcome.wall_time_s:.2f} s "
            f"({1e3 * outcome.wall_time_s / 300:.2f} ms per trial), "
            f"objective {100 * share:.1f} % of it, best {outcome.ranked_costs[0]:.4f} mm^2"
        )
    from trackcal.calib.optimise import LowerBoundPruner

    pp = problems(run, "paper", window_margin_m=0.0)["right"]
    plain = global_search(pp, trials=300, seed=0, sampler="tpe")
    pruned = global_search(pp, trials=300, seed=0, sampler="tpe", pruner=LowerBoundPruner(), chunks=5)
    print(
        f"tpe with the exact lower-bound pruner (Parseval form, 5 bin chunks): {pruned.pruned} of 300 pruned, "
        f"{pruned.wall_time_s:.2f} s against {plain.wall_time_s:.2f} s unpruned; best {pruned.ranked_costs[0]:.4f} "
        f"against {plain.ranked_costs[0]:.4f} mm^2: no gain, the sampler dominates"
    )


def bench_variants(quick: bool) -> None:
    section("5. variants, windows, priors: calibration / hold-out (last 25 %) / validation RMS [mm], both rails")
    orders = (1, 2)
    for order in orders:
        run = make_run(order, seed=5)
        truth = "first-order 0.5 Hz" if order == 1 else "Butterworth 0.4 Hz"
        configurations = [
            ("paper, 100 m context (default window)", "paper", {}),
            ("paper, window = stretch (Parseval)", "paper", {"window_margin_m": 0.0}),
            (
                "paper + weak priors k1, c2 (sd ln 2)",
                "paper",
                {"priors": {"k1_N_per_m": Prior(1.55e7, math.log(2)), "c2_N_s_per_m": Prior(3e4, math.log(2))}},
            ),
            ("sensor, 100 m context (default)", "sensor", {}),
            ("sensor, window = stretch (Parseval)", "sensor", {"window_margin_m": 0.0}),
            (
                "sensor, one corner only",
                "sensor",
                {"free": ("sensor_corner_hz", "gain", "k1_N_per_m", "c2_N_s_per_m", "position_offset_m")},
            ),
        ]
        table2 = problems(run, "paper")
        t2 = float(
            np.sqrt(np.mean([e**2 for rail in RAILS for e in validation_errors(table2[rail], {}, VALIDATION).values()]))
        )
        print(
            f"truth: quarter-bogie in time, {truth} sensor high-pass, "
            f"GPS offset 1 m, 9-15 m/s; Table 2 + Table 3 validation {t2:.3f}"
        )
        for label, variant, options in configurations:
            ps = problems(run, variant, **options)
            result = calibrate(ps, method="hybrid", seed=0)
            cal = float(np.sqrt(np.mean([result[r].misfit_rms_mm ** 2 for r in RAILS])))
            hold = [holdout_errors(ps[r], fraction=0.25, local_starts=1) for r in RAILS]
            hold_cal = float(np.sqrt(np.mean([h.calibration_rms_mm**2 for h in hold])))
            hold_test = float(np.sqrt(np.mean([h.holdout_rms_mm**2 for h in hold])))
            print(
                f"  {label:40s} calibration {cal:.3f}  hold-out: "
                f"fitted on 75 % {hold_cal:.3f} / held out {hold_test:.3f}  "
                f"validation {mean_validation(ps, result):.3f}  ({result.wall_time_s:.2f} s)"
            )
    # the misfit floor of the true model, noise-free, by window
    run = simulate_run(
        length_m=1400.0,
        speed_m_per_s=14.0,
        seed=1,
        baseline_degree=-1,
        displacement_noise_mm=0,
        trolley_noise_mm=0,
        vehicle=table3_vehicle(),
    )
    truth = {"sensor_corner_hz": 0.5, "second_corner_ratio": 0.0, "gain": 1.0}
    floors = []
    for margin in (0.0, 50.0, 100.0, 200.0):
        p = CalibrationProblem.from_arrays(
            run.milepost_m,
            run.displacement_m["right"],
            run.trolley_z_m["right"],
            14.0,
            stretch_m=(600.0, 756.5),
            variant="sensor",
            window_margin_m=margin,
            vehicle=table3_vehicle(),
        )
        floors.append(f"{margin:.0f} m: {ErrorMeasure(p).values_misfit_rms_mm(truth):.3f}")
    print(
        f"  misfit of the TRUE sensor model, noise-free (edge effects only), by context: {', '.join(floors)} mm "
        f"(signal {1000 * np.std(run.trolley_z_m['right']):.2f} mm RMS)"
    )


def bench_shipped_line() -> None:
    from trackcal.workflows.calibrate import build_problems
    from trackcal.io.shipped import LINES_DIR
    from trackcal.io.run_reader import read_run

    folder = LINES_DIR / "alicante-l1" / "run"
    if not (folder / "trolley.csv").exists():
        return
    section(
        "5b. the shipped line data/lines/alicante-l1 (richer bogie, 0.5 Hz + 0.1 Hz high-passes, 1 % gain errors, GPS)"
    )
    run = read_run(folder, require_trolley=True)
    stretch = (38300.0, 38456.5)
    windows = [(38700.0, 38856.5), (39300.0, 39456.5)]
    table2_problems, _ = build_problems(run, RAILS, stretch, variant="paper")
    table2 = [ErrorMeasure(table2_problems[r].with_stretch(w)).values_misfit_rms_mm({}) for r in RAILS for w in windows]
    print(
        f"stretch {stretch[0]:g}-{stretch[1]:g} m, validation {', '.join(f'{a:g}-{b:g}' for a, b in windows)} m; "
        f"Table 2 + Table 3 validation RMS per rail and window: {', '.join(f'{e:.3f}' for e in table2)} mm"
    )
    for variant in ("paper", "sensor"):
        ps, _ = build_problems(run, RAILS, stretch, variant=variant)
        tic = time.perf_counter()
        result = calibrate(ps, method="hybrid", seed=0)
        elapsed = time.perf_counter() - tic
        errors = [
            ErrorMeasure(ps[r].with_stretch(w)).values_misfit_rms_mm(result[r].values) for r in RAILS for w in windows
        ]
        hold = [holdout_errors(ps[r], fraction=0.2, local_starts=1).holdout_rms_mm for r in RAILS]
        print(
            f"  {variant:6s} calibration {', '.join(f'{result[r].misfit_rms_mm:.3f}' for r in RAILS)}  hold-out "
            f"{', '.join(f'{h:.3f}' for h in hold)}  validation "
            f"{', '.join(f'{e:.3f}' for e in errors)} mm  ({elapsed:.2f} s two rails)"
        )


def bench_identifiability(run) -> None:
    section("6. identifiability (right rail)")
    for variant in ("sensor", "paper"):
        ps = problems(run, variant)
        result = calibrate(ps["right"], method="hybrid", seed=0)
        report = analyse(ps["right"], result["right"])
        print(f"{variant}:")
        for name in ("k1_N_per_m", "c2_N_s_per_m"):
            print("  " + report.verdicts[name])
    resolution = band_resolution(
        156.5,
        (3.0, 70.0),
        {
            n: table2_filters()["right"].as_dict()[n]
            for n in ("k_a_rad_per_m", "k_b_rad_per_m", "k_c_rad_per_m", "k_d_rad_per_m", "k_e_rad_per_m")
        },
    )
    low, high = resolution["band_rad_per_m"]
    print(
        f"156.5 m window: dk {resolution['dk_rad_per_m']:.4f} rad/m, "
        f"band 3-70 m = {low:.4f}-{high:.3f} rad/m ({resolution['bins_in_band']} bins)"
    )
    for name, info in resolution["breakpoints"].items():
        print(
            f"  {name}: {info['value_rad_per_m']:.3f} rad/m ({info['wavelength_m']:.1f} m) "
            f"at bin {info['bin']:.2f}, in band: {info['in_band']}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="skip the larger baseline budgets")
    args = parser.parse_args()
    print(f"bench_calibration on {os.cpu_count()} cores (shared machine: timings are indicative)")
    tic = time.perf_counter()
    run = make_run(2, seed=5)
    print(f"simulated run: 1400 m, 2 rails, {time.perf_counter() - tic:.2f} s")
    bench_evaluations(run)
    bench_two_rails(run, args.quick)
    bench_global_stage(run)
    bench_variants(args.quick)
    bench_shipped_line()
    bench_identifiability(run)


if __name__ == "__main__":
    main()
