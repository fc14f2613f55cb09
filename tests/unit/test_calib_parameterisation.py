"""Parameterisation of a calibration: order by construction, bounds, frozen subsets, errors."""

import numpy as np
import pytest

from trackcal.calib.parameterisation import Parameterisation, ParameterSpec, Prior
from trackcal.calib.problem import CalibrationProblem
from trackcal.calib.variants import BREAKPOINTS, PAPER
from trackcal.io.paramfile import start_values, table2_filters
from trackcal.io.paramfile import table3_vehicle


def paper_parameterisation(free, **changes):
    specs = PAPER.specs("right", table3_vehicle(), start_values("paper", "right"))
    specs = [ParameterSpec(**{**s.__dict__, **changes.get(s.name, {})}) for s in specs]
    return Parameterisation(specs, free, PAPER.ordered)


@pytest.mark.parametrize(
    "free",
    [
        BREAKPOINTS,  # all free: one open run
        ("k_d_rad_per_m", "k_e_rad_per_m"),  # default: the top two, open above
        ("k_b_rad_per_m", "k_c_rad_per_m"),  # a run closed by frozen kA and kD: softmax gaps
        ("k_a_rad_per_m", "k_c_rad_per_m", "k_e_rad_per_m"),  # alternating
    ],
)
def test_any_u_gives_strictly_increasing_breakpoints(free):
    p = paper_parameterisation(free)
    lower, upper = p.u_bounds()
    rng = np.random.default_rng(0)
    for _ in range(300):
        u = rng.uniform(lower, upper)
        values = p.to_values(u)
        sequence = [values[name] for name in BREAKPOINTS]
        assert all(a < b for a, b in zip(sequence[:-1], sequence[1:])), sequence
        assert sequence[0] > 0
        for name in BREAKPOINTS:
            if name not in free:
                assert values[name] == p.specs[name].initial  # frozen exactly


@pytest.mark.parametrize("free", [BREAKPOINTS, ("k_b_rad_per_m", "k_c_rad_per_m"), PAPER.default_free])
def test_values_round_trip_and_unit_encoding_respects_bounds(free):
    p = paper_parameterisation(free)
    start = p.initial_values()
    u = p.from_values(start)
    back = p.to_values(u)
    for name in p.free:
        assert back[name] == pytest.approx(start[name], rel=1e-12)
    rng = np.random.default_rng(1)
    for _ in range(200):
        unit = {name: rng.uniform() for name in p.free}
        values = p.unit_to_values(unit)
        sequence = [values[name] for name in BREAKPOINTS]
        assert all(a < b for a, b in zip(sequence[:-1], sequence[1:]))
        for name in p.free:
            spec = p.specs[name]
            assert spec.lower <= values[name] <= spec.upper
        assert p.values_to_unit(values) == pytest.approx(unit, abs=1e-9)
        # and the physical values go to u and back
        assert p.to_values(p.from_values(values))["k_e_rad_per_m"] == pytest.approx(values["k_e_rad_per_m"], rel=1e-10)


def test_bad_bound_is_an_error_naming_the_parameter():
    with pytest.raises(ValueError, match="gain_2.*lower 2.0 must be below upper 1.0"):
        paper_parameterisation(("gain_2",), gain_2={"lower": 2.0, "upper": 1.0})
    with pytest.raises(ValueError, match="k1_N_per_m"):
        paper_parameterisation(("k1_N_per_m",), k1_N_per_m={"lower": 2e7, "upper": 2e7})
    milepost = np.arange(800) * 0.25
    with pytest.raises(ValueError, match="bounds of phase_slope_m: lower 1.0 must be below upper -1.0"):
        CalibrationProblem.from_arrays(
            milepost,
            np.zeros(800),
            np.zeros(800),
            14.0,
            variant="paper",
            initial=start_values("paper", "right"),
            bounds={"phase_slope_m": (1.0, -1.0)},
            vehicle=table3_vehicle(),
        )


def test_unknown_names_suggest_the_right_one():
    with pytest.raises(ValueError, match="did you mean 'gain_2'"):
        paper_parameterisation(("gain2",))
    milepost = np.arange(800) * 0.25
    with pytest.raises(ValueError, match="did you mean 'k1_N_per_m'"):
        CalibrationProblem.from_arrays(
            milepost,
            np.zeros(800),
            np.zeros(800),
            14.0,
            variant="paper",
            initial=start_values("paper", "right"),
            bounds={"k1_N_per_mm": (1e6, 1e8)},
            vehicle=table3_vehicle(),
        )
    with pytest.raises(ValueError, match="did you mean 'c2_N_s_per_m'"):
        CalibrationProblem.from_arrays(
            milepost,
            np.zeros(800),
            np.zeros(800),
            14.0,
            variant="paper",
            initial=start_values("paper", "right"),
            priors={"c2_Ns_per_m": Prior(3e4, 0.7)},
            vehicle=table3_vehicle(),
        )


def test_breakpoints_without_room_and_initial_outside_bounds_are_errors():
    # kB free between frozen kA = 0.040 and kC, but capped at 0.0405: less than the
    # minimum gap of 1e-3 rad/m above kA
    with pytest.raises(ValueError, match="k_b_rad_per_m.*no room"):
        paper_parameterisation(("k_b_rad_per_m",), k_b_rad_per_m={"lower": 0.0401, "upper": 0.0405, "initial": 0.0403})
    with pytest.raises(ValueError, match="frozen breakpoints out of order"):
        paper_parameterisation(("gain_2",), k_d_rad_per_m={"initial": 0.7})
    with pytest.raises(ValueError, match="initial value of gain_3"):
        paper_parameterisation(("gain_3",), gain_3={"initial": 9.0})


def test_table2_loaded_matches_the_shipped_file():
    import yaml

    from trackcal.io.shipped import PARAMETERS_DIR

    document = yaml.safe_load((PARAMETERS_DIR / "real_vibroengineering_table2_filter.yaml").read_text())
    for rail, block in document["rails"].items():
        assert table2_filters()[rail].as_dict() == {name: float(value) for name, value in block.items()}
