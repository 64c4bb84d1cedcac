"""Nearest-neighbour search in numpy, for truth queries in tests, scenes and plots.

A uniform hash grid with cells of edge R: the nearest reference point within
R of a query lies in one of the 3^d cells around it, so only those are
searched.  The work grows with the number of reference points within R of
each query, so the search deepens: R = max_distance/8, /4, /2, /1, each pass
only for the queries still without a neighbour (a neighbour found within R is
the exact nearest).  Queries with no reference point within ``max_distance``
get distance ``inf`` and index -1.  Memory is bounded by processing the
queries in blocks.
"""

from __future__ import annotations

import numpy as np


def nearest_neighbor(
    query: np.ndarray, reference: np.ndarray, max_distance: float, block: int = 65536
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest ``reference`` row of each ``query`` row (both (M, d) / (N, d), d = 2 or 3).

    Returns ``(distance (M,) float64 [same unit as the input], index (M,) int64)``;
    ``inf`` / -1 where no reference point lies within ``max_distance``.
    """
    q = np.ascontiguousarray(query, dtype=np.float64)
    r = np.ascontiguousarray(reference, dtype=np.float64)
    if q.ndim != 2 or r.ndim != 2 or q.shape[1] != r.shape[1] or q.shape[1] not in (2, 3):
        raise ValueError(f"query and reference must be (M, d) and (N, d) with d in (2, 3), got {q.shape}, {r.shape}")
    if not (max_distance > 0 and np.isfinite(max_distance)):
        raise ValueError(f"max_distance must be > 0 and finite, got {max_distance}")
    dist = np.full(q.shape[0], np.inf)
    idx = np.full(q.shape[0], -1, dtype=np.int64)
    todo = np.arange(q.shape[0])
    for radius in (max_distance / 8, max_distance / 4, max_distance / 2, max_distance):
        if todo.size == 0:
            break
        d, i = _within(q[todo], r, radius, block)
        found = i >= 0
        dist[todo[found]] = d[found]
        idx[todo[found]] = i[found]
        todo = todo[~found]
    return dist, idx


def _within(q: np.ndarray, r: np.ndarray, max_distance: float, block: int) -> tuple[np.ndarray, np.ndarray]:
    """One hash-grid pass with cells of edge ``max_distance`` (see the module docstring)."""
    m, d = q.shape
    best_d2 = np.full(m, np.inf)
    best_i = np.full(m, -1, dtype=np.int64)
    keep = np.isfinite(r).all(axis=1)
    r_idx = np.flatnonzero(keep)
    if m == 0 or r_idx.size == 0:
        return np.sqrt(best_d2), best_i
    r = r[r_idx]
    lo = r.min(axis=0) - max_distance
    cells_r = np.floor((r - lo) / max_distance).astype(np.int64)
    dims = cells_r.max(axis=0) + 4  # spare cells on each side: no key aliasing
    strides = np.cumprod(np.r_[1, dims[:-1]])
    key_r = (cells_r + 1) @ strides
    order = np.argsort(key_r, kind="stable")
    key_sorted = key_r[order]
    offsets = np.array(np.meshgrid(*[[-1, 0, 1]] * d, indexing="ij")).reshape(d, -1).T
    finite_q = np.isfinite(q).all(axis=1)
    for start in range(0, m, block):
        sl = slice(start, min(start + block, m))
        qb = q[sl]
        cq = np.floor((qb - lo) / max_distance).astype(np.int64) + 1
        inside = finite_q[sl] & np.all((cq >= 1) & (cq <= dims - 2), axis=1)
        qi_all = np.flatnonzero(inside)
        for off in offsets:
            keys = (cq[qi_all] + off) @ strides
            a = np.searchsorted(key_sorted, keys, side="left")
            b = np.searchsorted(key_sorted, keys, side="right")
            counts = b - a
            if counts.sum() == 0:
                continue
            qi = np.repeat(qi_all, counts)
            seg_start = np.repeat(a - np.cumsum(counts) + counts, counts)
            ri = order[seg_start + np.arange(counts.sum())]
            d2 = np.sum((qb[qi] - r[ri]) ** 2, axis=1)
            # per-query minimum over this offset's candidates
            pos = np.cumsum(counts) - counts
            nz = counts > 0
            mins = np.minimum.reduceat(d2, pos[nz])
            arg = np.empty(nz.sum(), dtype=np.int64)
            # index of the minimum within each segment
            seg_id = np.repeat(np.arange(nz.sum()), counts[nz])
            is_min = d2 == mins[seg_id]
            first = np.flatnonzero(is_min)
            arg_seg = seg_id[first]
            arg[arg_seg[::-1]] = ri[first[::-1]]  # first minimum wins
            targets = sl.start + qi_all[nz]
            better = mins < best_d2[targets]
            best_d2[targets[better]] = mins[better]
            best_i[targets[better]] = arg[better]
    dist = np.sqrt(best_d2)
    out_of_range = dist > max_distance
    dist[out_of_range] = np.inf
    best_i[out_of_range] = -1
    best_i[best_i >= 0] = r_idx[best_i[best_i >= 0]]
    return dist, best_i


def median_spacing(points: np.ndarray, max_samples: int = 20000, seed: int = 0) -> float:
    """[m] Median distance from a point of the cloud to its nearest other point.

    Measured on a random sample of ``m = min(max_samples, N // 20)`` points
    (at least 1; fixed ``seed``, so the same cloud gives the same value)
    against the other ``N - m`` points.  Leaving the sample out biases the
    value by at most ``sqrt(N / (N - m)) - 1`` = 2.6 % (a random cloud; a
    lattice keeps its spacing exactly).  The search radius starts at the
    spacing of N points spread evenly over the xy bounding box and grows 8x
    until more than half of the sample has a neighbour.  Non-finite rows are
    ignored.  Raises ``ValueError`` for fewer than 2 finite points, or when
    they all coincide.
    """
    p = np.asarray(points, dtype=np.float64)
    p = p[np.isfinite(p).all(axis=1)]
    n = len(p)
    if n < 2:
        raise ValueError(f"points: need at least 2 finite points to measure their spacing, got {n}")
    extent = np.ptp(p, axis=0)
    if not np.any(extent > 0):
        raise ValueError("points: all points coincide, their spacing is undefined")
    m = max(1, min(max_samples, n // 20))
    pick = np.zeros(n, dtype=bool)
    pick[np.random.default_rng(seed).choice(n, m, replace=False)] = True
    query, reference = p[pick], p[~pick]
    radius = max(float(np.sqrt(max(extent[0] * extent[1], 0.0) / n)), float(extent.max()) / n, 1e-9)
    dist = np.full(m, np.inf)
    while True:
        todo = ~np.isfinite(dist)
        dist[todo], _ = nearest_neighbor(query[todo], reference, 8.0 * radius)
        if np.count_nonzero(np.isfinite(dist)) * 2 > m or radius > float(extent.max()):
            break
        radius *= 8.0
    return float(np.median(dist))
