"""The motion of the train: a speed profile along the line and its exact inversion to time.

The speed wanted (``targets``) is piecewise constant in milepost. The
profile is the largest speed that obeys it, the acceleration limit (after a
rise of the target or a stop) and the braking limit (before a fall, a stop
or the end): a forward and a backward pass over a fine milepost grid on
``v^2``, which is linear in ``s`` at constant acceleration. Between grid
points the acceleration is constant, so time and position follow exactly:
``dt = 2 ds / (v_i + v_{i+1})``, ``s(t) = s_i + v_i tau + a_i tau^2 / 2``.
Stops add their dwell time standing still.

Travel towards decreasing mileposts (``direction=-1``) is planned on the
mirrored coordinate u = -milepost, where it is travel towards growing u:
each target's stretch ``[from_m, next from_m)`` and each stop are mirrored,
the train starts at ``end_milepost_m`` with the start speed and dwell, and
stops at ``start_milepost_m``. :class:`Motion` holds u and gives mileposts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trackcal.simulate.config import Speed, SpeedTarget, Stop

__all__ = ["Motion", "plan_motion", "mirrored_speed"]

_GRID_STEP_M = 0.1


@dataclass(frozen=True)
class Motion:
    """Leading-axle milepost as a function of time.

    ``arrival_s[i]`` is when the axle reaches ``travel_m[i]`` (for a stop,
    when it arrives; it leaves after the dwell) and ``speed_m_per_s[i]`` its
    speed there. ``dwell_after_s[i]`` is the standstill at that point.
    ``travel_m`` grows along the travel: it is ``direction * milepost``.
    ``recording_start_s`` is the time at which the recording starts (0
    unless there is a lead-in), ``duration_s`` the recorded duration.
    """

    travel_m: np.ndarray
    speed_m_per_s: np.ndarray
    arrival_s: np.ndarray
    dwell_after_s: np.ndarray
    recording_start_s: float
    duration_s: float
    direction: int = 1

    @property
    def milepost_m(self) -> np.ndarray:
        """Milepost of the grid points, in the order of travel [m]."""
        return self.direction * self.travel_m

    def state(self, time_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Milepost [m] and speed [m/s] of the leading axle at ``time_s`` (on the simulation clock)."""
        u, v = self._travel_state(time_s)
        return self.direction * u, v

    def _travel_state(self, time_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(time_s, dtype=float)
        departure = self.arrival_s + self.dwell_after_s
        # index of the last grid point left before t
        i = np.clip(np.searchsorted(departure, t, side="right") - 1, 0, self.travel_m.size - 2)
        waiting = t < departure[i]  # still standing at point i (only possible where dwell > 0 or before the start)
        tau = np.clip(t - departure[i], 0.0, None)
        ds = self.travel_m[i + 1] - self.travel_m[i]
        v0, v1 = self.speed_m_per_s[i], self.speed_m_per_s[i + 1]
        acceleration = (v1 * v1 - v0 * v0) / (2.0 * ds)
        travel_time = self.arrival_s[i + 1] - departure[i]
        tau = np.minimum(tau, travel_time)
        s = self.travel_m[i] + v0 * tau + 0.5 * acceleration * tau * tau
        v = np.maximum(v0 + acceleration * tau, 0.0)  # no -1e-14 at a standstill
        s = np.where(waiting, self.travel_m[i], np.minimum(s, self.travel_m[i + 1]))
        v = np.where(waiting, 0.0, v)
        before = t < departure[0]
        s = np.where(before, self.travel_m[0], s)
        v = np.where(before, self.speed_m_per_s[0], v)
        return s, v


def plan_motion(speed: Speed, direction: int = 1) -> Motion:
    """The speed profile and time table of :class:`Speed` (see the module docstring).

    ``direction`` +1 runs from ``start_milepost_m`` to ``end_milepost_m``,
    -1 from ``end_milepost_m`` to ``start_milepost_m``.
    """
    if direction not in (1, -1):
        raise ValueError(f"direction must be +1 or -1, got {direction!r}")
    motion = _plan_travel(speed if direction == 1 else mirrored_speed(speed))
    return Motion(
        motion.travel_m,
        motion.speed_m_per_s,
        motion.arrival_s,
        motion.dwell_after_s,
        motion.recording_start_s,
        motion.duration_s,
        direction,
    )


def mirrored_speed(speed: Speed) -> Speed:
    """``speed`` on u = -milepost: the same line run towards decreasing mileposts."""
    bounds = [t.from_m for t in speed.targets[1:]] + [speed.end_milepost_m]
    # a target held on [from_m, next) holds on (-next, -from_m] mirrored; the first of them
    # (the last stretch of the line) starts at the start of the mirrored run
    targets = [SpeedTarget(from_m=-upper, speed_kmh=t.speed_kmh) for t, upper in zip(speed.targets, bounds)][::-1]
    targets[0] = SpeedTarget(from_m=-speed.end_milepost_m, speed_kmh=targets[0].speed_kmh)
    return speed.model_copy(
        update={
            "start_milepost_m": -speed.end_milepost_m,
            "end_milepost_m": -speed.start_milepost_m,
            "targets": targets,
            "stops": [Stop(milepost_m=-stop.milepost_m, dwell_s=stop.dwell_s) for stop in speed.stops][::-1],
        }
    )


def _plan_travel(speed: Speed) -> Motion:
    lead_in_m = speed.start_speed_kmh / 3.6 * speed.lead_in_s if speed.start_speed_kmh > 0 else 0.0
    first = speed.start_milepost_m - lead_in_m
    count = int(np.ceil((speed.end_milepost_m - first) / _GRID_STEP_M)) + 1
    s = np.linspace(first, speed.end_milepost_m, count)
    starts = np.array([t.from_m for t in speed.targets])
    values = np.array([t.speed_kmh for t in speed.targets]) / 3.6
    # target changes and stops are grid points of their own, so that no interval straddles them
    exact = [m for m in starts if first < m < speed.end_milepost_m] + [stop.milepost_m for stop in speed.stops]
    if lead_in_m > 0:
        exact.append(speed.start_milepost_m)
    s = np.unique(np.concatenate([s, exact]))
    s = s[np.concatenate([[True], np.diff(s) > 1e-6])]  # drop near-duplicates of the linspace
    for m in exact:
        s[np.argmin(np.abs(s - m))] = m
    count = s.size

    def target_at(points: np.ndarray, side: str) -> np.ndarray:
        return values[np.clip(np.searchsorted(starts, points, side=side) - 1, 0, values.size - 1)]

    # at a change of target the lower of the two holds at that very point
    target = np.minimum(target_at(s, "right"), target_at(s, "left"))
    if lead_in_m > 0:  # the run-in is at the start speed, so the recording starts at it
        target[s <= speed.start_milepost_m] = speed.start_speed_kmh / 3.6
    cap = target**2
    pinned = np.full(count, np.inf)  # v^2 that must hold exactly at a point
    pinned[0] = (speed.start_speed_kmh / 3.6) ** 2
    pinned[-1] = (speed.end_speed_kmh / 3.6) ** 2
    stop_index = {}
    for stop in speed.stops:
        index = int(np.argmin(np.abs(s - stop.milepost_m)))
        pinned[index] = 0.0
        stop_index[index] = stop.dwell_s
    if np.any(np.diff(s) <= 0):
        raise ValueError("stops too close together for the motion grid")
    cap = np.minimum(cap, pinned)
    if pinned[0] > target[0] ** 2 + 1e-9 or pinned[-1] > target[-1] ** 2 + 1e-9:
        raise ValueError("start_speed_kmh / end_speed_kmh exceed the speed target there")
    v2 = cap.copy()
    v2[0] = pinned[0]
    steps = np.diff(s)
    for i in range(1, count):  # acceleration limit
        v2[i] = min(v2[i], v2[i - 1] + 2.0 * speed.acceleration_m_per_s2 * steps[i - 1])
    for i in range(count - 2, -1, -1):  # braking limit
        v2[i] = min(v2[i], v2[i + 1] + 2.0 * speed.braking_m_per_s2 * steps[i])
    if abs(v2[0] - pinned[0]) > 1e-6 or abs(v2[-1] - pinned[-1]) > 1e-6:
        raise ValueError(
            "the start or end speed cannot be reached within the limits of acceleration and braking "
            f"(start {np.sqrt(v2[0]) * 3.6:.1f} km/h, end {np.sqrt(v2[-1]) * 3.6:.1f} km/h)"
        )
    v = np.sqrt(np.maximum(v2, 0.0))
    moving_pairs = v[:-1] + v[1:]
    if np.any(moving_pairs <= 0):
        raise ValueError("the train would stand still between two grid points (two stops too close together?)")
    dwell = np.zeros(count)
    for index, seconds in stop_index.items():
        dwell[index] = seconds
    if speed.start_speed_kmh == 0:
        dwell[0] = speed.dwell_start_s
    dt = 2.0 * steps / moving_pairs
    arrival = np.concatenate([[0.0], np.cumsum(dt + dwell[:-1])])
    end_dwell = speed.dwell_end_s if speed.end_speed_kmh == 0 else 0.0
    dwell[-1] = end_dwell
    recording_start = speed.lead_in_s if speed.start_speed_kmh > 0 else 0.0
    # the lead-in ends where the leading axle passes start_milepost_m
    if speed.start_speed_kmh > 0:
        recording_start = float(np.interp(speed.start_milepost_m, s, arrival))
    duration = float(arrival[-1] + end_dwell - recording_start)
    return Motion(s, v, arrival, dwell, recording_start, duration)
