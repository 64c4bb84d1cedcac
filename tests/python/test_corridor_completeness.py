"""Completeness of heading_astar in L corridors, checked against an independent reference.

The reference (``corridor_reference.py``, numpy only) searches the robot's configuration space on a
0.02 m x 0.02 m x 2 deg pose grid; the analytic bound for a W x L rectangle turning a right-angle
corner is L <= 2 (sqrt(2) w - W).  heading_astar is checked at 8 heading slots (the default) and at
16 (``GraphConfig.headings``, knight moves on the lattice), which turns the corner from 0.75 m.  Widths,
verdicts and what remains: ``docs/planner.md``, "Completeness in L corridors: the reference".
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
import pytest

import corridor_reference as cr
import mmnav

ROBOT = mmnav.RobotProfile.builtin("artaban")
L, W = ROBOT.length, ROBOT.width
BOUND = cr.analytic_min_width(L, W)  # [m] 0.636 for the artaban
#: [m] how far the true wall may reach into the box of a found path: the planner sees the walls
#: as sampled points (400 per m^2), and between samples the true surface lies up to a few mm nearer.
SAMPLING_TOLERANCE = 0.01

FINE = 16  #: the heading count that turns the corner down to 0.75 m
NO_TURN = ("8 heading slots on the 0.1 m lattice: heading_astar does not get round the corner (no vertex "
           "of leg 2 is reachable), where the reference passes from 0.68 m; needs 16/32 headings "
           "(issue 11 item 1)")
NO_COLUMN = ("8 heading slots: heading_astar turns the corner (a vertex of leg 2 is reachable) but not onto "
             "the goal vertex's lattice column: every move is along the heading, and in a leg narrower than "
             "L sin 45 + W cos 45 = 0.955 m the 45-degree turns of a sideways step do not fit; needs 16/32 "
             "headings (issue 11 item 1)")
NO_TURN_16 = ("16 heading slots: 0.70 m lies 0.064 m above the bound and the reference passes, but no "
              "sequence of the 16-slot lattice's moves and in-place turns gets the box round the corner")


@functools.lru_cache(maxsize=None)
def _scene(width: float, margin: float = 0.0, headings: int = 8,
           seed: int = 0) -> tuple[cr.LCorridor, np.ndarray, np.ndarray, Any]:
    """(corridor, cloud, is_wall, graph) of the L corridor of ``width`` [m]."""
    c = cr.LCorridor(width)
    cloud, is_wall = cr.corridor_cloud(c, seed=seed)
    graph = mmnav.build_graph(mmnav.build_map(cloud, ROBOT), ROBOT,
                              mmnav.GraphConfig(obstacle_margin=margin, headings=headings))
    return c, cloud, is_wall, graph


def _plan(width: float, margin: float = 0.0, headings: int = 8, seed: int = 0) -> mmnav.PlanResult:
    c, _, _, graph = _scene(width, margin, headings, seed)
    return mmnav.plan(graph, c.start, c.goal, start_heading=0.0, algorithm="heading_astar")


def _check_path(width: float, margin: float, r: mmnav.PlanResult, tolerance: float, headings: int = 8,
                seed: int = 0) -> None:
    """The path is valid for evaluate_path, clear of the wall samples in the body band, and the true
    walls reach at most ``tolerance`` [m] into its box at every vertex, through every turn and along
    every move."""
    c, cloud, is_wall, graph = _scene(width, margin, headings, seed)
    ev = mmnav.evaluate_path(graph, r.path, r.headings)
    assert ev.collision_free and ev.on_graph, ev.message
    poses = cr.motion_poses(r.path, r.headings)
    wall = cloud[is_wall]
    band = wall[(wall[:, 2] >= ROBOT.max_step) & (wall[:, 2] <= ROBOT.height)]
    assert cr.poses_free(band, poses, L, W, margin).all()
    true_walls = cr.wall_outline_points(cr.l_corridor_walls(c), 0.002)
    assert cr.poses_free(true_walls, poses, L - 2 * tolerance, W - 2 * tolerance).all()


# ------------------------------------------------------------------ the reference itself
def test_analytic_bound_is_the_equality_case() -> None:
    assert BOUND == pytest.approx(0.6364, abs=1e-4)
    assert L == pytest.approx(2 * (math.sqrt(2) * BOUND - W))


@pytest.mark.parametrize("width", [0.58, 0.60, 0.68, 0.72])
def test_reference_agrees_with_the_analytic_bound(width: float) -> None:
    assert cr.corridor_verdict(width, L, W).passable == (width > BOUND)


def test_reference_proves_both_sides_of_the_bound() -> None:
    """Shrunk by the grid's rounding the box still cannot pass at 0.60 m (so no motion exists); grown
    by the sweep between grid poses and the point spacing it passes at 0.68 m (so one exists)."""
    assert not cr.corridor_verdict(0.60, L, W, rigorous="impassable").passable
    assert cr.corridor_verdict(0.68, L, W, rigorous="passable").passable


def test_reference_with_a_margin_lies_within_the_bounds_of_the_rounded_box() -> None:
    """With margin m the rounded box contains L x (W + 2m) and lies in (L + 2m) x (W + 2m), so its
    bound lies between those two rectangles' bounds (0.707 and 0.742 m at m = 0.05 m)."""
    m = 0.05
    lo, hi = cr.analytic_min_width(L, W + 2 * m), cr.analytic_min_width(L + 2 * m, W + 2 * m)
    assert (lo, hi) == (pytest.approx(0.7071, abs=1e-4), pytest.approx(0.7425, abs=1e-4))
    assert not cr.corridor_verdict(0.68, L, W, m, rigorous="impassable").passable
    assert cr.corridor_verdict(0.78, L, W, m, rigorous="passable").passable


def test_grid_and_single_pose_checks_agree() -> None:
    c = cr.LCorridor(0.9)
    pts = cr.wall_outline_points(cr.l_corridor_walls(c))
    xs, ys = np.arange(2.3013, 3.4, 0.07), np.arange(-0.4007, 0.9, 0.07)  # off the walls' exact contacts
    thetas = np.radians([0.0, 17.0, 45.0, 90.0, 133.0])
    for margin in (0.0, 0.03):
        free = cr.free_pose_grid(pts, xs, ys, thetas, L, W, margin)
        tt, yy, xx = np.meshgrid(thetas, ys, xs, indexing="ij")
        poses = np.column_stack([xx.ravel(), yy.ravel(), tt.ravel()])
        assert np.array_equal(cr.poses_free(pts, poses, L, W, margin), free.ravel())
        assert 0.05 < free.mean() < 0.95


# ------------------------------------------------------------------ negative side: below the bound
@pytest.mark.parametrize("headings", [8, 16, 32])
@pytest.mark.parametrize("width", [0.52, 0.55, 0.58, 0.60, 0.62, 0.63])
def test_below_the_bound_heading_astar_reports_no_path(width: float, headings: int) -> None:
    assert width < BOUND
    assert not cr.corridor_verdict(width, L, W).passable
    r = _plan(width, headings=headings)
    assert r.status == "no_path", r.message


def test_narrower_than_any_lattice_row_fits_the_start_is_invalid() -> None:
    r = _plan(0.50)
    assert not r.has_path
    assert r.status in ("no_path", "start_invalid"), r.message


@pytest.mark.parametrize("headings", [8, FINE])
@pytest.mark.parametrize("width", [0.66, 0.70])
def test_below_the_bound_after_the_margin_heading_astar_reports_no_path(width: float, headings: int) -> None:
    m = 0.05
    assert width < cr.analytic_min_width(L, W + 2 * m)
    assert not cr.corridor_verdict(width, L, W, m).passable
    r = _plan(width, m, headings)
    assert r.status == "no_path", r.message


# ------------------------------------------------------------------ positive side: above the bound
@pytest.mark.parametrize("width", [
    pytest.param(0.70, marks=pytest.mark.xfail(strict=True, reason=NO_TURN)),
    pytest.param(0.75, marks=pytest.mark.xfail(strict=True, reason=NO_TURN)),
    pytest.param(0.80, marks=pytest.mark.xfail(strict=True, reason=NO_TURN)),
    pytest.param(0.85, marks=pytest.mark.xfail(strict=True, reason=NO_COLUMN)),
    pytest.param(0.90, marks=pytest.mark.xfail(strict=True, reason=NO_COLUMN)),
    0.95, 1.00, 1.05, 1.10, 1.20,
])
def test_passable_corridor_is_found_and_the_path_clears_the_walls(width: float) -> None:
    assert cr.corridor_verdict(width, L, W, rigorous="passable").passable
    r = _plan(width)
    assert r.status == "found", r.message
    _check_path(width, 0.0, r, SAMPLING_TOLERANCE)


@pytest.mark.parametrize("width", [
    pytest.param(0.70, marks=pytest.mark.xfail(strict=True, reason=NO_TURN_16)),
    0.75, 0.80, 0.85, 0.90, 0.95, 1.00, 1.10, 1.20,
])
def test_with_16_headings_passable_corridors_from_075_are_found_and_clear(width: float) -> None:
    """The 8-slot xfails above (0.75-0.90 m) pass with 16 headings (seed 0)."""
    assert cr.corridor_verdict(width, L, W, rigorous="passable").passable
    r = _plan(width, headings=FINE)
    assert r.status == "found", r.message
    _check_path(width, 0.0, r, SAMPLING_TOLERANCE, FINE)


@pytest.mark.parametrize("seed", [1, 2])
@pytest.mark.parametrize("width", [0.85, 0.90])
def test_with_16_headings_the_issue_widths_are_found_for_other_scans(width: float, seed: int) -> None:
    r = _plan(width, headings=FINE, seed=seed)
    assert r.status == "found", r.message
    _check_path(width, 0.0, r, SAMPLING_TOLERANCE, FINE, seed)


@pytest.mark.parametrize("width", [0.85, 0.90])
def test_the_corner_is_turned_where_the_goal_column_is_missed(width: float) -> None:
    c, _, _, graph = _scene(width)
    pos = graph.positions
    goal_v, _ = graph.nearest_vertex(c.goal)
    row = np.flatnonzero((np.abs(pos[:, 1] - pos[goal_v, 1]) < 1e-6) & (np.abs(pos[:, 0] - c.leg1) < 0.5 * width))
    found = [r for r in (mmnav.plan(graph, c.start, pos[v], start_heading=0.0) for v in row) if r.found]
    assert found
    _check_path(width, 0.0, found[0], SAMPLING_TOLERANCE)


@pytest.mark.parametrize(("width", "headings"), [(1.00, 8), (1.10, 8), (0.85, FINE), (0.90, FINE)])
def test_with_a_margin_above_the_sampling_gap_the_path_clears_the_true_walls(width: float, headings: int) -> None:
    r = _plan(width, 0.01, headings)
    assert r.status == "found", r.message
    _check_path(width, 0.01, r, 0.0, headings)


# ------------------------------------------------------------------ the default graph with plan_refined
def _plan_refined(width: float, algorithm: str = "heading_astar",
                  seed: int = 0) -> tuple[mmnav.PlanResult, mmnav.TraversabilityGraph]:
    c, cloud, _, graph = _scene(width, 0.0, mmnav.GraphConfig().headings, seed)
    return mmnav.plan_refined(mmnav.build_map(cloud, ROBOT), ROBOT, graph, c.start, c.goal, start_heading=0.0,
                              algorithm=algorithm)  # type: ignore[arg-type]


@pytest.mark.parametrize("width", [0.75, 0.80, 0.85, 0.90, 0.95, 1.00, 1.20])
def test_plan_refined_on_the_default_graph_finds_passable_corridors_from_075(width: float) -> None:
    """From the default 8-slot graph, the corners that need finer headings are planned at 16."""
    r, g = _plan_refined(width)
    assert r.status == "found", r.message
    assert (g.num_headings == 8) == (width >= 0.95)
    assert ("headings=16" in r.message) == (g.num_headings == 16)
    _check_path(width, 0.0, r, SAMPLING_TOLERANCE, g.num_headings)


@pytest.mark.parametrize("width", [0.58, 0.62])
def test_plan_refined_below_the_bound_is_no_path_at_the_finest_lattice(width: float) -> None:
    r, g = _plan_refined(width)
    assert r.status == "no_path"
    assert g.num_headings == mmnav.planning.HEADING_REFINEMENT[-1]
    assert "headings=32" in r.message


def test_plan_refined_leaves_a_found_path_and_the_vertex_search_alone() -> None:
    c, _, _, graph = _scene(1.10, 0.0, mmnav.GraphConfig().headings, 0)
    r, g = _plan_refined(1.10)
    direct = mmnav.plan(graph, c.start, c.goal, start_heading=0.0)
    assert g is graph and r.cost == direct.cost and r.message == direct.message
    np.testing.assert_array_equal(r.path, direct.path)
    r, g = _plan_refined(0.85, algorithm="astar")
    assert g.num_headings == 8
    assert r.status == mmnav.plan(g, cr.LCorridor(0.85).start, cr.LCorridor(0.85).goal, algorithm="astar").status
