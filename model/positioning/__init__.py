"""Position, speed and milepost of every accelerometer sample from GPS fixes.

Pure array functions (no I/O). Coordinates are in a projected CRS [m]
(the survey CRS), times on the accelerometer clock [s].

Method
------
The paper (section 4) resamples the 5 Hz fixes linearly to the 100 Hz
accelerometer clock (:func:`resample_linear`) and takes the speed from
successive positions, eq. (1) (:func:`speed_eq1`). On raw fixes with 1-3 m
of noise this turns metres of position noise into metres-per-second of speed
noise, and the sum of the distances between noisy fixes overstates the
distance travelled by tens of per cent at 5 Hz and tram speeds
(:func:`path_length`). Here instead:

1. :func:`smooth_track`: a Rauch-Tung-Striebel smoother (forward Kalman
   filter and backward pass) with a white-jerk (constant-acceleration)
   kinematic model on x and y, on the irregular fix times; gaps get
   prediction only. x and y share the model, the noise and the fix times,
   so they share one 3x3 covariance recursion (two state columns).
2. :meth:`SmoothedTrack.at`: states between fixes by quintic Hermite
   interpolation of the smoothed position, velocity and acceleration. For
   the white-jerk model this is exact: given the two neighbouring states,
   the conditional mean of a triply integrated white noise is the quintic
   Hermite interpolant, and by the Markov property the smoothed estimate
   between fixes is that interpolant of the smoothed states.
3. Speed = |v| of the smoothed velocity: eq. (1) made robust. Standstills
   (speed below 0.3 m/s for at least 1 s, :func:`find_standstills`) get
   speed 0.
4. Along-track distance s(t) = integral of that speed
   (:func:`along_track_distance`): no distance accrues while stopped.
5. Milepost. Without a survey (:func:`anchor_reference`): find where the
   smoothed track passes the reference point (closest approach, refined by
   a local quadratic fit of x(s), y(s) over +-30 m, or extrapolation along
   the end direction when the run does not reach it), then
   milepost = milepost_ref +/- (s - s_ref). With a survey
   (:func:`milepost_from_survey`): project the track onto the surveyed
   centreline where they overlap, after estimating the slowly varying GPS
   bias from how the track's shape fits the centreline's (observable
   across the track everywhere, along it only where the line curves), and
   continue by integrated distance outside the surveyed stretch,
   continuously at its ends.

What limits the milepost
------------------------
White noise averages out in the smoother (what remains, ~0.35 m per axis
at 1.5 m and 5 Hz, is the floor: 0.4 m rms of milepost on simulated runs).
A bias b(t) that wanders slowly (GPS error correlated over ~100 s, ~1 m rms)
does not: it looks exactly like motion. The smoothed track is the true one
moved by b(t); it passes the reference point at the wrong instant, and from
there its length grows by d(b_along) - kappa b_across ds (an offset curve).
The two effects cancel at the anchor, and the milepost of the sample taken
at time t is off by

    b_along(t) - integral from the reference to t of kappa b_across ds,

i.e. by the along-track bias of that very moment: where the GPS put the
antenna along the track when the sample was taken. No choice of anchor
removes it; anchoring on many points near the reference only keeps the
anchor's own white noise out. With 1 m rms of bias per axis that is 1 m rms
of milepost, and it is what the tests measure (1.1 m rms, of which all but
the 0.4-0.45 m floor is the bias term above). A surveyed stretch that curves
makes part of the along-track bias observable (the GPS track's shape must
fit the centreline's); on a straight it is not, whatever the survey.

References
----------
.. [1] Real et al., Journal of Vibroengineering (the Alicante tram paper),
   section 4, eq. (1).
.. [2] H. E. Rauch, F. Tung, C. T. Striebel, "Maximum likelihood estimates
   of linear dynamic systems", AIAA Journal 3 (1965) 1445-1450.
.. [3] Y. Bar-Shalom, X. R. Li, T. Kirubarajan, Estimation with
   Applications to Tracking and Navigation, Wiley (2001), sec. 6.2
   (white-jerk / continuous Wiener process acceleration model).
"""

from __future__ import annotations

from trackcal.model.positioning.fixes import (
    DEFAULT_JERK_PSD_M2_PER_S5,
    STANDSTILL_SPEED_M_PER_S,
    STANDSTILL_MIN_DURATION_S,
    Gap,
    Standstill,
    resample_linear,
    find_gaps,
    speed_eq1,
    path_length,
)
from trackcal.model.positioning.smoother import (
    SmoothedTrack,
    smooth_track,
    find_standstills,
    detect_standstill_fixes,
    along_track_distance,
)
from trackcal.model.positioning.polyline import (
    PolylineProjection,
    polyline_chainage,
    project_onto_polyline,
)
from trackcal.model.positioning.reference import (
    ReferenceAnchor,
    anchor_reference,
    milepost_from_reference,
)
from trackcal.model.positioning.survey import (
    SurveyAnchor,
    survey_mileposts_from_reference,
    milepost_from_survey,
    milepost_shift_by_correlation,
)
from trackcal.model.positioning.locate import (
    PositionSolution,
    locate,
)

__all__ = [
    "DEFAULT_JERK_PSD_M2_PER_S5",
    "STANDSTILL_SPEED_M_PER_S",
    "STANDSTILL_MIN_DURATION_S",
    "Gap",
    "Standstill",
    "SmoothedTrack",
    "PolylineProjection",
    "ReferenceAnchor",
    "SurveyAnchor",
    "PositionSolution",
    "resample_linear",
    "find_gaps",
    "speed_eq1",
    "path_length",
    "smooth_track",
    "find_standstills",
    "detect_standstill_fixes",
    "along_track_distance",
    "polyline_chainage",
    "project_onto_polyline",
    "anchor_reference",
    "milepost_from_reference",
    "survey_mileposts_from_reference",
    "milepost_from_survey",
    "milepost_shift_by_correlation",
    "locate",
]
