"""Projection of points onto a surveyed centreline (a polyline) and its chainage.

Part of :mod:`trackcal.model.positioning` (the method is described there).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PolylineProjection", "polyline_chainage", "project_onto_polyline"]

# Geometry


def polyline_chainage(x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
    """Cumulative length along a polyline [m], 0 at the first vertex.

    Parameters
    ----------
    x_m, y_m : numpy.ndarray
        Vertices in a projected plane [m], shape (n,).

    Returns
    -------
    numpy.ndarray
        (n,) chainage of each vertex [m], non-decreasing.
    """
    return np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x_m), np.diff(y_m)))])


@dataclass(frozen=True)
class PolylineProjection:
    """Feet of points projected onto a polyline.

    Attributes
    ----------
    segment
        Index i of the segment (vertex i to i+1) holding the foot, shape (m,).
    fraction
        Position of the foot on that segment, 0..1; below 0 / above 1 where
        the point lies before the first / beyond the last vertex
        (extrapolated along the end segment).
    lateral_m
        Signed distance from the line, positive to the left of its direction [m].
    inside
        True where the foot lies on the polyline (not beyond its ends).
    tangent
        Unit direction of the segment, shape (m, 2).
    """

    segment: np.ndarray
    fraction: np.ndarray
    lateral_m: np.ndarray
    inside: np.ndarray
    tangent: np.ndarray

    def interpolate(self, vertex_values: np.ndarray) -> np.ndarray:
        """A quantity given at the vertices (chainage, milepost), at the feet (linear, extrapolated at the ends).

        Parameters
        ----------
        vertex_values : array_like
            (n,) the quantity at each vertex of the polyline, any unit.

        Returns
        -------
        numpy.ndarray
            (m,) the quantity at each foot, same unit.
        """
        values = np.asarray(vertex_values, dtype=float)
        return values[self.segment] + self.fraction * (values[self.segment + 1] - values[self.segment])


#: k-d trees of the vertices of the last few polylines projected onto: (x, y, tree).
_RECENT_TREES: list[tuple[np.ndarray, np.ndarray, object]] = []


def _vertex_tree(lx: np.ndarray, ly: np.ndarray):
    """The k-d tree of a polyline's vertices, built once for a line that is projected onto again.

    The same survey is projected onto several times per pass (the track,
    three bias iterations, the corrected feet) and for every pass of a day;
    building its tree took as long as querying it. A line is recognised by
    equal vertices (compared in full, so a changed line gets a new tree).
    """
    from scipy.spatial import cKDTree  # scipy.spatial only for large problems

    for x, y, tree in _RECENT_TREES:
        if x.shape == lx.shape and np.array_equal(x, lx) and np.array_equal(y, ly):
            return tree
    tree = cKDTree(np.column_stack([lx, ly]))
    _RECENT_TREES.insert(0, (lx.copy(), ly.copy(), tree))
    del _RECENT_TREES[4:]
    return tree


def project_onto_polyline(point_x_m, point_y_m, line_x_m, line_y_m, *, neighbours: int = 3) -> PolylineProjection:
    """Project points onto a polyline (vectorised).

    Small problems are solved exactly against every segment. Large ones
    search only the segments next to the ``neighbours`` nearest vertices
    (k-d tree), which is exact for a densely and evenly sampled line such as
    a trolley survey (rows every ~0.5 m) or a 100 Hz track.

    Parameters
    ----------
    point_x_m, point_y_m : array_like
        Points to project [m], scalars or shape (m,).
    line_x_m, line_y_m : array_like
        Vertices of the polyline [m], shape (n,), n >= 2.
    neighbours : int
        Large problems: how many nearest vertices' segments are searched per point.

    Returns
    -------
    PolylineProjection
        Per point its segment, fraction along it, signed lateral offset [m], whether it falls inside, and the
        segment's unit tangent.
    """
    px = np.atleast_1d(np.asarray(point_x_m, dtype=float))
    py = np.atleast_1d(np.asarray(point_y_m, dtype=float))
    lx = np.asarray(line_x_m, dtype=float)
    ly = np.asarray(line_y_m, dtype=float)
    if lx.size < 2:
        raise ValueError("a polyline needs at least two vertices")
    # x and y as separate arrays throughout: numpy is several times faster on
    # them than on (points, candidates, 2) arrays and einsum.
    dx, dy = np.diff(lx), np.diff(ly)
    length2 = np.maximum(dx * dx + dy * dy, 1e-18)
    n_segments = dx.size

    if px.size * n_segments <= 500_000:
        candidates = np.broadcast_to(np.arange(n_segments), (px.size, n_segments))
    else:
        _, nearest = _vertex_tree(lx, ly).query(np.column_stack([px, py]), k=min(neighbours, lx.size))
        nearest = np.atleast_2d(nearest.T).T if nearest.ndim == 1 else nearest
        candidates = np.concatenate([nearest - 1, nearest], axis=1)
        candidates = np.clip(candidates, 0, n_segments - 1)
    rel_x = px[:, None] - lx[candidates]
    rel_y = py[:, None] - ly[candidates]
    seg_x, seg_y = dx[candidates], dy[candidates]
    u = (rel_x * seg_x + rel_y * seg_y) / length2[candidates]
    u_clipped = np.clip(u, 0.0, 1.0)
    # the point's offset from its foot on each candidate segment
    off_x = rel_x - u_clipped * seg_x
    off_y = rel_y - u_clipped * seg_y
    distance2 = off_x * off_x + off_y * off_y
    best = np.argmin(distance2, axis=1)
    rows = np.arange(px.size)
    segment = candidates[rows, best]
    fraction = u[rows, best]
    # Beyond the ends: extrapolate along the end segment; inside: clip.
    at_start = (segment == 0) & (fraction < 0)
    at_end = (segment == n_segments - 1) & (fraction > 1)
    fraction = np.where(at_start | at_end, fraction, np.clip(fraction, 0.0, 1.0))
    length = np.sqrt(length2[segment])
    tangent = np.column_stack([dx[segment] / length, dy[segment] / length])
    lateral = tangent[:, 0] * (py - ly[segment]) - tangent[:, 1] * (px - lx[segment])
    inside = ~(at_start | at_end)
    # Inside, a point nearer a vertex than any segment interior: distance to it.
    lateral = np.where(inside, np.sign(lateral) * np.sqrt(distance2[rows, best]), lateral)
    return PolylineProjection(segment=segment, fraction=fraction, lateral_m=lateral, inside=inside, tangent=tangent)


# ---------------------------------------------------------------------------
# Milepost without a survey: the reference point
