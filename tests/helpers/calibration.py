"""Known parameters of the paper variant that calibration tests recover or search for."""

from trackcal.io.paramfile import table2_filters

#: Table 2 (right rail) with the breakpoints, gains and phase moved off their printed values,
#: and k1, c2 off Table 3, so that a fit starting from the defaults has something to find.
TRUTH = dict(
    table2_filters()["right"].as_dict(),
    k_d_rad_per_m=0.35,
    k_e_rad_per_m=0.9,
    gain_2=1.2,
    gain_3=0.6,
    phase_cutoff_rad_per_m=1.2,
    phase_slope_m=0.5,
    phase_offset_rad=0.8,
    k1_N_per_m=2.0e7,
    c2_N_s_per_m=4.0e4,
)
