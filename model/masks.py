"""Boolean masks along a series: where they are true, as index ranges."""

from __future__ import annotations

import numpy as np

__all__ = ["true_runs"]


def true_runs(mask: np.ndarray) -> list[tuple[np.intp, np.intp]]:
    """The maximal runs of consecutive true values of a 1-D mask, in order.

    Parameters
    ----------
    mask : numpy.ndarray
        (N,) booleans (or 0/1) along a series, e.g. where samples are finite or the vehicle is moving.

    Returns
    -------
    list of (start, stop)
        Per run its first index and one past its last (``mask[start:stop]`` is all true, numpy integers); empty
        when nothing is true.
    """
    edges = np.flatnonzero(np.diff(np.concatenate([[0], np.asarray(mask).astype(np.int8), [0]])))
    return list(zip(edges[::2], edges[1::2]))
