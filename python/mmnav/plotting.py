"""Pictures of a traversability map seen from above, in the manner of paper Fig. 2.

Free points are coloured by slope, elevation or cost; obstacle points are
drawn in a contrasting red.  Points are drawn from low to high, so on
multi-level scenes the upper surface (a bridge deck) covers the one below.
Axes are x and y in metres (input frame), with equal aspect and a colour bar.

Uses matplotlib's Agg backend (no display needed).  Importing this module
does not change the global backend: figures are built on an explicit Agg
canvas.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Literal

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from .mapping import FREE, TraversabilityMap
from .robot import RobotProfile

ColorBy = Literal["slope", "elevation", "cost"]
COLOR_MODES: tuple[str, ...] = ("slope", "elevation", "cost")
OBSTACLE_COLOR = (0.84, 0.15, 0.16, 1.0)  # red, against the viridis / terrain / blue maps of free ground
_CMAPS = {"slope": "viridis", "elevation": "terrain", "cost": "Blues"}


def obstacle_distance_grid(m: TraversabilityMap, cap: float) -> np.ndarray:
    """(ny, nx) [m] distance from each cell centre to the nearest cell whose
    top level is an obstacle, exact on the grid up to ``cap`` [m] (inf beyond)."""
    g = m.grid
    obstacle = m.layer("label") == 1  # NaN (empty) compares False
    dist = np.full(obstacle.shape, np.inf)
    dist[obstacle] = 0.0
    k = int(math.ceil(cap / g.resolution))
    ny, nx = obstacle.shape
    for dy in range(-k, k + 1):
        for dx in range(-k, k + 1):
            d = math.hypot(dx, dy) * g.resolution
            if d == 0.0 or d > cap:
                continue
            # cells (iy, ix) with an obstacle at (iy + dy, ix + dx)
            src = obstacle[max(dy, 0): ny + min(dy, 0), max(dx, 0): nx + min(dx, 0)]
            dst = dist[max(-dy, 0): ny + min(-dy, 0), max(-dx, 0): nx + min(-dx, 0)]
            np.minimum(dst, np.where(src, d, np.inf), out=dst)
    return dist


def map_cost(m: TraversabilityMap, robot: RobotProfile) -> np.ndarray:
    """(N',) a per-point picture of the terrain cost of paper Eq. 1, NaN on obstacles.

    With unit weights: ``P(dist) + theta / max_slope``, where
    ``P(dist) = exp(-(dist / sigma)^2)`` is the collision penalty of Sec. 2.1
    with A = 1 and sigma = r_robot, set to 1 (its maximum) inside the r_robot
    disk (a hard collision), and theta [rad] the point's slope (capped at
    max_slope).  ``dist`` [m] is taken on the map grid: from the point's cell
    to the nearest cell whose top level is an obstacle.  Dimensionless, in
    [0, 2].  The graph stage computes the planner's real node cost.
    """
    pts = m.points
    cost = np.full(len(pts), np.nan)
    free = m.labels == FREE
    r = robot.circumscribed_radius
    g = m.grid
    grid_dist = obstacle_distance_grid(m, 3.0 * r)
    ix = np.clip(((pts[free, 0] - g.x0) // g.resolution).astype(np.int64), 0, g.nx - 1)
    iy = np.clip(((pts[free, 1] - g.y0) // g.resolution).astype(np.int64), 0, g.ny - 1)
    dist = grid_dist[iy, ix]
    penalty = np.where(dist < r, 1.0, np.exp(-((dist / r) ** 2)))
    cost[free] = penalty + np.minimum(m.slope[free] / robot.max_slope, 1.0)
    return cost


def plot_map(
    m: TraversabilityMap,
    *,
    color: ColorBy = "slope",
    robot: RobotProfile | None = None,
    ax: Any = None,
    title: str | None = None,
    max_points: int = 400_000,
) -> Figure:
    """Draw ``m`` from above into ``ax`` (a new figure shaped to the map if None); returns the figure.

    Coordinates beyond 10 km (UTM) are drawn relative to a 100 m-rounded
    origin that the axis labels name (``x - 512700 [m]``).

    ``color``: ``"slope"`` (theta [deg]), ``"elevation"`` (z [m]) or
    ``"cost"`` (see :func:`map_cost`; needs ``robot``, default artaban).
    At most ``max_points`` points are drawn (a deterministic subsample).
    """
    if color not in COLOR_MODES:
        raise ValueError(f"color must be one of {COLOR_MODES}, got {color!r}")
    robot = robot if robot is not None else RobotProfile.builtin("artaban")
    pts = m.points
    lo = pts[:, :2].min(axis=0) if len(pts) else np.zeros(2)
    hi = pts[:, :2].max(axis=0) if len(pts) else np.ones(2)
    if ax is None:
        aspect = float((hi[1] - lo[1] + 1e-9) / (hi[0] - lo[0] + 1e-9))
        figsize = (max(4.5, 9.0 / aspect + 2.0), 9.0) if aspect > 1 else (10.0, max(4.0, 8.0 * aspect + 1.5))
        fig = Figure(figsize=figsize, layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    # Large (UTM-sized) coordinates: draw relative to a round origin, named in the labels.
    origin = np.where(np.abs(lo) > 1e4, np.floor(lo / 100.0) * 100.0, 0.0)
    free = m.labels == FREE
    if color == "slope":
        values, label = np.degrees(m.slope), "slope θ [deg] (paper Eq. 3)"
        norm = Normalize(0.0, max(math.degrees(robot.max_slope), 1.0))
    elif color == "elevation":
        values, label = pts[:, 2], "elevation z [m]"
        z = pts[:, 2] if len(pts) else np.zeros(1)
        norm = Normalize(float(np.min(z)), float(np.max(z)) + 1e-9)
    else:
        values, label = map_cost(m, robot), "cost: collision + slope terms of Eq. 1 (unit weights)"
        norm = Normalize(0.0, 2.0)
    mappable = ScalarMappable(norm=norm, cmap=_CMAPS[color])
    rgba = np.empty((len(pts), 4))
    rgba[:] = OBSTACLE_COLOR
    rgba[free] = mappable.to_rgba(np.nan_to_num(values[free]))
    order = np.argsort(pts[:, 2], kind="stable")  # low first: upper levels end on top
    if len(order) > max_points:
        order = order[np.linspace(0, len(order) - 1, max_points).astype(np.int64)]
    xy = pts[order, :2] - origin
    if len(xy):
        dx, dy = (max(float(v), 1e-6) for v in np.ptp(xy, axis=0)) if len(xy) > 1 else (1.0, 1.0)
        spacing = math.sqrt(dx * dy / len(xy))  # [m] mean point spacing over the bounding box
        # [points/m] with equal aspect: the axes get about 75 % x 85 % of the figure
        scale = min(0.75 * fig.get_figwidth() * 72.0 / dx, 0.85 * fig.get_figheight() * 72.0 / dy)
        size = float(np.clip((1.3 * spacing * scale) ** 2, 0.05, 30.0))
        ax.scatter(xy[:, 0], xy[:, 1], c=rgba[order], s=size, marker="s", linewidths=0, rasterized=True)
    ax.set_aspect("equal")
    ax.set_xlabel(f"x - {origin[0]:.0f} [m]" if origin[0] else "x [m]")
    ax.set_ylabel(f"y - {origin[1]:.0f} [m]" if origin[1] else "y [m]")
    n_free = int(free.sum())
    ax.set_title(title or f"traversability map: {n_free} free, {len(pts) - n_free} obstacle points")
    fig.colorbar(mappable, ax=ax, label=label, shrink=0.85)
    ax.legend(handles=[Patch(color=OBSTACLE_COLOR, label="obstacle (C_obs)")], loc="upper right", fontsize=8)
    return fig


def save_map_png(
    m: TraversabilityMap,
    path: str | os.PathLike[str],
    *,
    color: ColorBy = "slope",
    robot: RobotProfile | None = None,
    title: str | None = None,
    dpi: int = 150,
) -> Path:
    """Draw ``m`` with :func:`plot_map` and write it as a PNG; returns the path."""
    out = Path(path)
    if not out.parent.is_dir():
        raise ValueError(f"cannot write '{out}': directory '{out.parent}' does not exist")
    fig = plot_map(m, color=color, robot=robot, title=title)
    fig.savefig(out, dpi=dpi, format="png")
    return out
