"""Tests of the multi-model pure pursuit controller (paper Sec. 2.3, Eqs. 14-22).

Each test checks a property against an independent reference: rotation
matrices built here from elementary rotations, the equations re-evaluated
from the logged errors, or geometry of the test path.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mmnav
from mmnav.controller import (
    Command,
    ControllerConfig,
    MultiModelPurePursuit,
    ReferencePath,
    RobotState,
    wrap_angle,
)

ARTABAN = mmnav.RobotProfile.builtin("artaban")
X3 = mmnav.RobotProfile.builtin("x3")
DIFF_DRIVE = dataclasses.replace(ARTABAN, name="diffdrive", omnidirectional=False)
LINE = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]])


def rot_zyx(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R_RW = Rz(yaw) Ry(pitch) Rx(roll), built from elementary rotations."""
    cx, sx = math.cos(roll), math.sin(roll)
    cy, sy = math.cos(pitch), math.sin(pitch)
    cz, sz = math.cos(yaw), math.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def step_once(robot, position, yaw=0.0, path=LINE, roll=0.0, pitch=0.0, **cfg) -> Command:
    c = MultiModelPurePursuit(robot, ControllerConfig(**cfg))
    return c.step(RobotState(position=np.asarray(position, float), roll=roll, pitch=pitch, yaw=yaw), path)


# --------------------------------------------------------------------------- model selection
def test_large_lateral_offset_selects_omni():
    cmd = step_once(ARTABAN, [0.0, 2.0, 0.0])
    assert abs(cmd.delta_psi) > ControllerConfig().delta_psi
    assert cmd.model == "omni"


def test_aligned_and_level_selects_unicycle():
    cmd = step_once(ARTABAN, [1.0, 0.02, 0.0], yaw=0.01)
    assert abs(cmd.delta_psi) < 0.1 and abs(cmd.z_disp) < 1e-12
    assert cmd.model == "unicycle"
    assert cmd.vy == 0.0 and cmd.vz == 0.0 and cmd.v > 0


def test_z_step_selects_omni():
    # aligned with the path, but the lookahead point sits 0.3 m above the robot
    step = np.array([[0, 0, 0], [1.0, 0, 0], [1.0, 0, 0.3], [5, 0, 0.3]], float)
    cmd = step_once(ARTABAN, [0.8, 0.0, 0.0], path=step)
    assert cmd.z_disp == pytest.approx(0.3)
    assert abs(cmd.delta_psi) < 1e-9
    assert cmd.model == "omni"
    assert cmd.vz > 0


def test_forced_models_are_the_baselines():
    assert step_once(ARTABAN, [0.0, 2.0, 0.0], model="unicycle").model == "unicycle"
    assert step_once(ARTABAN, [1.0, 0.0, 0.0], model="omni").model == "omni"


def test_robot_lacking_a_model_never_gets_it():
    step = np.array([[0, 0, 0], [1.0, 0, 0], [1.0, 0, 0.3], [5, 0, 0.3]], float)
    for pos, path in (([0.0, 2.0, 0.0], LINE), ([0.8, 0, 0], step), ([0.5, 0, 0], LINE)):
        assert step_once(DIFF_DRIVE, pos, path=path).model == "unicycle"
        assert step_once(X3, pos, path=path).model == "omni"


def test_forcing_a_missing_model_is_refused():
    with pytest.raises(ValueError, match="controller.model.*x3"):
        MultiModelPurePursuit(X3, ControllerConfig(model="unicycle"))
    with pytest.raises(ValueError, match="controller.model.*diffdrive"):
        MultiModelPurePursuit(DIFF_DRIVE, ControllerConfig(model="omni"))


# --------------------------------------------------------------------------- Eq. 14 with the full rotation
@settings(max_examples=200, deadline=None)
@given(
    roll=st.floats(-1.0, 1.0), pitch=st.floats(-1.0, 1.0), yaw=st.floats(-math.pi, math.pi),
    px=st.floats(-3, 3), py=st.floats(-3, 3), pz=st.floats(-1, 1),
)
def test_error_is_world_offset_in_robot_frame(roll, pitch, yaw, px, py, pz):
    cmd = step_once(ARTABAN, [px, py, pz], yaw=yaw, roll=roll, pitch=pitch)
    R = rot_zyx(roll, pitch, yaw)
    expected = R.T @ (cmd.lookahead - np.array([px, py, pz]))
    np.testing.assert_allclose(cmd.error, expected, atol=1e-12)
    assert cmd.e_R is cmd.error
    ex, ey, ez = expected
    assert cmd.d == pytest.approx(math.hypot(ex, ey), abs=1e-12)  # Eq. 15
    assert cmd.delta_psi == pytest.approx(math.atan2(ey, ex), abs=1e-12)  # Eq. 16
    assert cmd.z_disp == pytest.approx(ez, abs=1e-12)  # Eq. 17


def test_lookahead_is_at_arc_length_ld_along_the_path():
    # an L-shaped path: the lookahead wraps around the corner at arc length L_d
    path = np.array([[0, 0, 0], [1, 0, 0], [1, 3, 0]], float)
    cmd = step_once(ARTABAN, [0.8, 0.0, 0.0], path=path, lookahead_distance=0.5)
    np.testing.assert_allclose(cmd.lookahead, [1.0, 0.3, 0.0], atol=1e-12)
    assert cmd.progress == pytest.approx(0.8)


# --------------------------------------------------------------------------- control laws
@settings(max_examples=300, deadline=None)
@given(
    x=st.floats(-5, 15), y=st.floats(-5, 5), z=st.floats(-1, 1), yaw=st.floats(-math.pi, math.pi),
    roll=st.floats(-0.5, 0.5), pitch=st.floats(-0.5, 0.5),
    k_v=st.floats(0.01, 50), k_omega=st.floats(0.01, 50), u_uni=st.floats(0.01, 3), u_omni=st.floats(0.01, 3),
    w_max=st.floats(0.01, 3), model=st.sampled_from(["multi", "unicycle", "omni"]),
)
def test_saturation_limits_are_never_exceeded(x, y, z, yaw, roll, pitch, k_v, k_omega, u_uni, u_omni, w_max, model):
    cmd = step_once(ARTABAN, [x, y, z], yaw=yaw, roll=roll, pitch=pitch, k_v=k_v, k_omega=k_omega,
                    u_max_uni=u_uni, u_max_omni=u_omni, omega_max=w_max, model=model)
    assert abs(cmd.yaw_rate) <= w_max * (1 + 1e-12)
    if cmd.model == "unicycle":
        assert abs(cmd.v) <= u_uni * (1 + 1e-12)
        if not cmd.goal_phase:  # at the goal the robot stops (and may turn to the goal heading)
            # Eq. 21 (saturated) and Eq. 22 (saturated), recomputed from the logged errors
            assert cmd.v == pytest.approx(np.clip(k_v * cmd.d * math.cos(cmd.delta_psi), -u_uni, u_uni),
                                          abs=1e-12)
            assert cmd.yaw_rate == pytest.approx(np.clip(k_omega * cmd.delta_psi, -w_max, w_max), abs=1e-12)
    else:
        assert math.sqrt(cmd.vx ** 2 + cmd.vy ** 2 + cmd.vz ** 2) <= u_omni * (1 + 1e-12)
        if not cmd.goal_phase:
            D = float(np.linalg.norm(cmd.error))  # Eqs. 19-20
            expected = np.zeros(3) if D < 1e-3 else min(u_omni / D, 1.0) * cmd.error
            np.testing.assert_allclose(cmd.body_velocity, expected, atol=1e-12)


def test_omni_dead_zone_below_epsilon():
    # robot sits on the goal of a path shorter than L_d but outside the goal tolerance: D < ε gives u = 0
    path = np.array([[0, 0, 0], [0.3, 0, 0]], float)
    cmd = step_once(X3, [0.3 - 0.0005, 0, 0], path=path, epsilon=1e-3, goal_tolerance=1e-4)
    assert cmd.model == "omni" and not cmd.goal_phase
    assert (cmd.vx, cmd.vy, cmd.vz) == (0.0, 0.0, 0.0)


def test_omni_yaw_policies():
    tangent = step_once(ARTABAN, [0.0, 2.0, 0.0], yaw=0.5, yaw_policy="tangent")
    assert tangent.model == "omni"
    assert tangent.yaw_rate == pytest.approx(-min(1.5 * 0.5, ARTABAN.max_yaw_rate))  # turn toward path heading 0
    hold = step_once(ARTABAN, [0.0, 2.0, 0.0], yaw=0.5, yaw_policy="hold")
    assert hold.yaw_rate == 0.0


def test_min_turning_radius_limits_yaw_rate():
    car = dataclasses.replace(DIFF_DRIVE, name="car", min_turning_radius=2.0)
    cmd = step_once(car, [0.0, 1.0, 0.0], yaw=0.0)
    assert cmd.model == "unicycle"
    assert abs(cmd.yaw_rate) <= abs(cmd.v) / 2.0 + 1e-12


# --------------------------------------------------------------------------- progress
def hairpin(gap: float, leg: float = 5.0) -> np.ndarray:
    """Out along +x, a half circle of diameter ``gap``, back along +x at y = gap."""
    xs = np.linspace(0, leg, int(leg / 0.1) + 1)
    a = np.linspace(-math.pi / 2, math.pi / 2, 16)[1:-1]
    r = gap / 2
    out = np.column_stack([xs, np.zeros_like(xs)])
    tip = np.column_stack([leg + r * np.cos(a), r + r * np.sin(a)])
    back = np.column_stack([xs[::-1], np.full_like(xs, gap)])
    p = np.vstack([out, tip, back])
    return np.column_stack([p, np.zeros(len(p))])


def point_at_arc_length(path: np.ndarray, s: float) -> np.ndarray:
    """Reference: linear interpolation of the path at cumulative arc length ``s``."""
    cum = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))))
    return np.array([np.interp(s, cum, path[:, i]) for i in range(3)])


def test_progress_is_monotone_on_a_hairpin():
    """The return leg is 0.3 m away, closer than L_d = 0.6 m: a nearest-point search over the
    whole path would jump there.  Driving the robot along the outbound leg, even displaced
    toward the return leg, the projection must stay on the outbound leg and never go back."""
    path = hairpin(0.3)
    c = MultiModelPurePursuit(ARTABAN)
    prev = -1.0
    for x in np.arange(0.0, 4.5, 0.05):
        cmd = c.step(RobotState(position=[x, 0.14, 0.0]), path)  # 0.14 m off, just inside the mid line
        assert cmd.progress >= prev
        assert cmd.progress == pytest.approx(x, abs=1e-9)  # projection on the outbound leg
        # lookahead at arc length progress + L_d (around the tip near its end), never on the return leg
        np.testing.assert_allclose(cmd.lookahead, point_at_arc_length(path, x + 0.6), atol=1e-9)
        prev = cmd.progress
    # now the robot is displaced past the mid line, nearer the return leg: progress must not jump to it
    cmd = c.step(RobotState(position=[4.5, 0.2, 0.0]), path)
    assert cmd.progress == pytest.approx(4.5, abs=1e-9)
    # and moving backwards never lowers progress
    cmd = c.step(RobotState(position=[2.0, 0.0, 0.0]), path)
    assert cmd.progress >= prev


def test_new_path_object_restarts_and_reset_forgets():
    c = MultiModelPurePursuit(ARTABAN)
    c.step(RobotState(position=[5.0, 0, 0]), LINE)
    assert c.progress == pytest.approx(5.0)
    c.step(RobotState(position=[2.0, 0, 0]), LINE)
    assert c.progress == pytest.approx(5.0)  # monotone
    c.reset()
    c.step(RobotState(position=[2.0, 0, 0]), LINE)
    assert c.progress == pytest.approx(2.0)
    other = LINE + [0.0, 0.5, 0.0]  # a different path: start over on it
    c.step(RobotState(position=[1.0, 0.5, 0]), other)
    assert c.progress == pytest.approx(1.0)


def test_equal_copies_of_the_path_keep_the_progress():
    """A caller that rebuilds the array every cycle (np.asarray, a slice) must not reset progress."""
    path = hairpin(0.3)
    c = MultiModelPurePursuit(ARTABAN)
    for x in np.arange(0.0, 4.5, 0.05):
        c.step(RobotState(position=[x, 0.14, 0.0]), path.copy())
    cmd = c.step(RobotState(position=[4.5, 0.2, 0.0]), np.array(path.tolist()))
    assert cmd.progress == pytest.approx(4.5, abs=1e-9)  # no restart: the return leg was not taken
    moved = path + [0.0, 1.0, 0.0]  # a different path starts over on it
    cmd = c.step(RobotState(position=[1.0, 1.0, 0.0]), moved)
    assert cmd.progress == pytest.approx(1.0, abs=1e-9)
    # The same points with clearance are a different path (the lookahead depends on it) ...
    tight = ReferencePath(moved, clearance=np.full(len(moved), 0.1))
    c.step(RobotState(position=[2.0, 1.0, 0.0]), tight)
    assert c.path is not None and c.path.clearance is not None
    # ... and an equal copy of that one keeps the progress.
    cmd = c.step(RobotState(position=[2.05, 1.0, 0.0]), ReferencePath(moved, clearance=np.full(len(moved), 0.1)))
    assert cmd.progress == pytest.approx(2.05, abs=1e-9)


def test_plan_like_objects_are_accepted():
    class Plan:
        found = True
        status = "found"
        path = LINE
        headings = np.zeros(2)

    cmd = step_once(ARTABAN, [1.0, 0, 0], path=Plan())
    assert cmd.model == "unicycle"

    class NoPath(Plan):
        found = False
        status = "no_path"

    with pytest.raises(ValueError, match="no_path"):
        step_once(ARTABAN, [1.0, 0, 0], path=NoPath())


# --------------------------------------------------------------------------- goal
def test_goal_stop_then_turn_to_goal_heading():
    ref = ReferencePath(LINE, goal_heading=math.pi / 2)
    c = MultiModelPurePursuit(ARTABAN)
    cmd = c.step(RobotState(position=[9.99, 0, 0], yaw=0.0), ref)
    assert cmd.goal_phase and not cmd.goal_reached
    assert (cmd.vx, cmd.vy, cmd.vz) == (0.0, 0.0, 0.0)
    assert cmd.yaw_rate > 0
    cmd = c.step(RobotState(position=[9.99, 0, 0], yaw=math.pi / 2 - 0.01), ref)
    assert cmd.goal_reached and cmd.yaw_rate == 0.0


def test_start_equal_to_goal_loop_is_not_reached_at_start():
    loop = np.array([[0, 0, 0], [3, 0, 0], [3, 3, 0], [0, 3, 0], [0, 0, 0]], float)
    cmd = step_once(ARTABAN, [0.0, 0.0, 0.0], path=loop)
    assert not cmd.goal_phase and cmd.v > 0


# --------------------------------------------------------------------------- chattering guard
def test_hysteresis_and_dwell_rules():
    c = MultiModelPurePursuit(ARTABAN, ControllerConfig(delta_psi=0.5, hysteresis=0.5, min_dwell_time=0.0))
    # start omni (large heading error), then a heading error between (1-h) δψ and δψ keeps omni
    assert c.step(RobotState(position=[0, 0, 0], yaw=1.0), LINE).model == "omni"
    assert c.step(RobotState(position=[0, 0, 0], yaw=0.4), LINE).model == "omni"
    assert c.step(RobotState(position=[0, 0, 0], yaw=0.2), LINE).model == "unicycle"
    assert c.step(RobotState(position=[0, 0, 0], yaw=0.4), LINE).model == "unicycle"  # leaves only at δψ
    assert c.step(RobotState(position=[0, 0, 0], yaw=0.6), LINE).model == "omni"

    d = MultiModelPurePursuit(ARTABAN, ControllerConfig(delta_psi=0.5, min_dwell_time=1.0))
    assert d.step(RobotState(position=[0, 0, 0], yaw=1.0, t=0.0), LINE).model == "omni"
    assert d.step(RobotState(position=[0, 0, 0], yaw=0.0, t=0.5), LINE).model == "omni"  # dwell holds
    assert d.step(RobotState(position=[0, 0, 0], yaw=0.0, t=1.1), LINE).model == "unicycle"
    with pytest.raises(ValueError, match="state.t"):
        d.step(RobotState(position=[0, 0, 0], t=0.2), LINE)


# --------------------------------------------------------------------------- public read-only surface
_READ_ONLY_PATH = ("points", "headings", "goal_heading", "clearance", "arc_length", "length", "merged_x", "merged_y",
                   "merged_z", "merged_arc_length", "merged_clearance", "constant_z", "segment_count",
                   "segment_length", "segment_horizontal_length", "segment_heading", "direction_x", "direction_y",
                   "direction_z")


def test_reference_path_surface_describes_the_merged_geometry() -> None:
    """A duplicate point is merged (its clearance is the smaller one); a vertical segment has no heading."""
    pts = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0], [3.0, 4.0, 0.0], [3.0, 4.0, 2.0], [3.0, 0.0, 2.0]])
    ref = ReferencePath(pts, headings=[0.0, 1.0, 1.0, 1.0, -1.5], clearance=[1.0, 0.7, 0.4, np.nan, 2.0])
    assert ref.merged_x == (0.0, 3.0, 3.0, 3.0) and ref.merged_y == (0.0, 4.0, 4.0, 0.0)
    assert ref.merged_z == (0.0, 0.0, 2.0, 2.0)
    assert ref.segment_count == 3 and ref.segment_length == (5.0, 2.0, 4.0)
    assert ref.merged_arc_length == (0.0, 5.0, 7.0, 11.0) == tuple(ref.arc_length.tolist()) and ref.length == 11.0
    assert ref.segment_horizontal_length == (5.0, 0.0, 4.0)
    assert (ref.direction_x, ref.direction_y, ref.direction_z) == ((0.6, 0.0, 0.0), (0.8, 0.0, -1.0), (0.0, 1.0, 0.0))
    assert ref.segment_heading[0] == pytest.approx(math.atan2(4.0, 3.0)) and ref.segment_heading[1] is None
    assert ref.segment_heading[2] == pytest.approx(-math.pi / 2)
    assert ref.merged_clearance == (1.0, 0.4, math.inf, 2.0)  # min over the merged pair; NaN -> inf
    assert not ref.constant_z and ReferencePath(LINE).constant_z and ReferencePath(LINE).merged_clearance is None
    assert ref.goal_heading == -1.5


def test_reference_path_surface_is_read_only() -> None:
    ref = ReferencePath(LINE, headings=[0.0, 0.0], clearance=[1.0, 1.0])
    for name in _READ_ONLY_PATH:
        with pytest.raises(AttributeError):
            setattr(ref, name, getattr(ref, name))
    for name in ("points", "headings", "clearance", "arc_length"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(ref, name)[0] = 0.0
    for name in ("merged_x", "segment_length", "segment_heading", "merged_clearance"):
        assert isinstance(getattr(ref, name), tuple)  # no item assignment either


def test_controller_surface_for_closed_loop_callers() -> None:
    """The bounds and the projection that rollout reads, and command_fields == step on floats."""
    c = MultiModelPurePursuit(ARTABAN, ControllerConfig(u_max_uni=0.5, search_window=1.5, goal_tolerance=0.1))
    assert (c.u_max_uni, c.u_max_omni, c.omega_max) == (0.5, ARTABAN.max_speed, ARTABAN.max_yaw_rate)
    assert c.speed_bound == 0.5 and c.search_window == 1.5 and c.goal_tolerance == 0.1
    assert MultiModelPurePursuit(ARTABAN, ControllerConfig(model="omni", u_max_uni=0.5)).speed_bound == 0.8
    assert MultiModelPurePursuit(X3).speed_bound == X3.max_speed
    for name in ("u_max_uni", "u_max_omni", "omega_max", "speed_bound", "search_window", "goal_tolerance",
                 "segment", "progress", "path"):
        with pytest.raises(AttributeError):
            setattr(c, name, getattr(c, name))
    with pytest.raises(ValueError, match=r"state.pitch must be finite, got nan"):
        c.check_state(0.0, 0.0, 0.0, 0.0, math.nan, 0.0, 0.0)
    c.check_state(1e308, 1e308, 0.0, 0.0, 0.0, 0.0, 0.0)
    path = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [2.0, 2.0, 0.0], [4.0, 2.0, 0.0]])
    twin = MultiModelPurePursuit(ARTABAN)
    twin.set_path(path)
    stepper = MultiModelPurePursuit(ARTABAN)
    for k in range(40):
        x, y, yaw = 0.1 * k, 0.02 * k, 0.03 * k
        r = twin.command_fields(x, y, 0.0, 0.0, 0.0, yaw, 0.02 * k)
        cmd = stepper.step(RobotState(position=[x, y, 0.0], yaw=yaw, t=0.02 * k), path)
        assert r == (cmd.model, cmd.vx, cmd.vy, cmd.vz, cmd.yaw_rate, tuple(cmd.lookahead.tolist()),
                     tuple(cmd.error.tolist()), cmd.d, cmd.delta_psi, cmd.z_disp, cmd.progress, cmd.goal_phase,
                     cmd.goal_reached)
        assert (twin.segment, twin.progress) == (stepper.segment, stepper.progress)
    assert twin.segment == 1 and 2.0 < twin.progress < 4.0
    with pytest.raises(ValueError, match="no path set"):
        MultiModelPurePursuit(ARTABAN).command_fields(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match=r"state.position\[2\] must be finite"):
        twin.command_fields(0.0, 0.0, math.inf, 0.0, 0.0, 0.0, 0.0)


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("field,value", [
    ("lookahead_distance", 0.0), ("lookahead_distance", -0.1), ("lookahead_distance", float("nan")),
    ("k_v", 0.0), ("k_v", -1.0), ("k_omega", 0.0), ("delta_psi", 0.0), ("delta_psi", 4.0), ("delta_z", -1.0),
    ("u_max_uni", 0.0), ("u_max_omni", -2.0), ("omega_max", 0.0), ("epsilon", 0.0), ("goal_tolerance", 0.0),
    ("goal_heading_tolerance", -1.0), ("hysteresis", 1.0), ("hysteresis", -0.1), ("min_dwell_time", -1.0),
    ("search_window", 0.0), ("yaw_policy", "spin"), ("model", "bicycle"), ("k_v", "fast"), ("k_v", True),
    ("lookahead_min", 0.0), ("lookahead_min", -0.4), ("lookahead_clearance", 0.0),
])
def test_bad_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=f"controller.{field}"):
        ControllerConfig(**{field: value})


def test_bad_config_after_mutation_is_caught_by_the_controller():
    cfg = ControllerConfig()
    cfg.lookahead_distance = -1.0
    with pytest.raises(ValueError, match=r"controller.lookahead_distance must be > 0 \[m\], got -1.0"):
        MultiModelPurePursuit(ARTABAN, cfg)


@pytest.mark.parametrize("path,match", [
    (np.zeros((1, 3)), "at least 2 points"),
    (np.zeros((0, 3)), "at least 2 points"),
    (np.zeros((4, 2)), r"shape \(K, 3\)"),
    (np.array([[0, 0, 0], [1, np.nan, 0]]), "finite"),
    (np.array([[0, 0, 0], [np.inf, 0, 0]]), "finite"),
])
def test_bad_path_raises(path, match):
    with pytest.raises(ValueError, match=f"path.*{match}"):
        step_once(ARTABAN, [0, 0, 0], path=path)


def test_bad_clearance_raises():
    with pytest.raises(ValueError, match=r"path clearance must have shape \(2,\)"):
        ReferencePath(LINE, clearance=[1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="path clearance must be >= 0"):
        ReferencePath(LINE, clearance=[1.0, -0.5])


# --------------------------------------------------------------------------- lookahead near obstacles
#: An L-shaped path: 4 m along +x, then 4 m along +y, waypoints every 0.1 m.
_L_PATH = np.vstack([np.column_stack([np.arange(0.0, 4.0, 0.1), np.zeros(40), np.zeros(40)]),
                     np.column_stack([np.full(41, 4.0), np.arange(0.0, 4.05, 0.1), np.zeros(41)])])


def _corner_cut(traj: mmnav.Trajectory) -> float:
    """[m] how far the trajectory cuts inside the corner at (4, 0): the largest
    distance from the L path of the points in the inner quadrant."""
    p = traj.position[:, :2]
    inner = (p[:, 0] < 4.0) & (p[:, 1] > 0.0)
    return float(np.max(np.minimum(4.0 - p[inner, 0], p[inner, 1]))) if inner.any() else 0.0


@pytest.mark.parametrize("model", ["unicycle", "omni"])
def test_small_clearance_shortens_the_lookahead_so_the_corner_is_cut_less(model):
    """Where the path's clearance is at most the circumscribed radius, the
    lookahead shrinks to lookahead_min: pure pursuit cuts the corner less
    (about in proportion to the lookahead) and slows there."""
    tight = np.where(np.hypot(_L_PATH[:, 0] - 4.0, _L_PATH[:, 1]) < 1.5, 0.3, np.inf)
    cfg = ControllerConfig(model=model)
    free = mmnav.rollout(ReferencePath(_L_PATH, clearance=np.full(len(_L_PATH), np.inf)), ARTABAN, config=cfg)
    near = mmnav.rollout(ReferencePath(_L_PATH, clearance=tight), ARTABAN, config=cfg)
    fixed = mmnav.rollout(ReferencePath(_L_PATH, clearance=tight), ARTABAN,
                          config=dataclasses.replace(cfg, lookahead_min=None))
    assert free.reached and near.reached and fixed.reached
    # Unbounded clearance, or the feature off: the same trajectory.
    np.testing.assert_array_equal(free.position, fixed.position)
    cut_free, cut_near = _corner_cut(free), _corner_cut(near)
    assert cut_near < 0.8 * cut_free, (cut_near, cut_free)
    # Slower through the tight stretch, so the run takes longer.
    assert near.t[-1] > free.t[-1]


def test_lookahead_follows_the_clearance_ramp():
    """L = lookahead_min at clearance <= r, L_d at >= r + lookahead_clearance,
    linear in between: the command's lookahead point lies that far along a
    straight path from the robot standing on it."""
    r = ARTABAN.circumscribed_radius
    cfg = ControllerConfig(lookahead_distance=0.6, lookahead_min=0.3, lookahead_clearance=0.5)
    for c, want in ((0.1, 0.3), (r, 0.3), (r + 0.25, 0.45), (r + 0.5, 0.6), (5.0, 0.6)):
        ref = ReferencePath(LINE, clearance=[c, c])
        cmd = MultiModelPurePursuit(ARTABAN, cfg).step(RobotState(position=np.array([1.0, 0.0, 0.0])), ref)
        assert cmd.lookahead[0] - 1.0 == pytest.approx(want, abs=1e-9), c
    # A lookahead_distance below the default lookahead_min is valid, and never lengthened.
    short = ControllerConfig(lookahead_distance=0.3)
    cmd = MultiModelPurePursuit(ARTABAN, short).step(RobotState(position=np.array([1.0, 0.0, 0.0])),
                                                     ReferencePath(LINE, clearance=[0.1, 0.1]))
    assert cmd.lookahead[0] - 1.0 == pytest.approx(0.3, abs=1e-9)


def test_plan_results_carry_the_graph_clearance_to_the_controller():
    sc = mmnav.scenes.doorway(seed=0)
    g = mmnav.build_graph(mmnav.build_map(sc.points, ARTABAN), ARTABAN)
    r = mmnav.plan(g, sc.start, sc.goal)
    assert r.found and r.clearance.shape == (len(r.path),)
    np.testing.assert_array_equal(r.clearance, g.clearance[r.vertices])
    assert np.nanmin(r.clearance) < ARTABAN.circumscribed_radius  # through the door
    ref = ReferencePath.from_any(r)
    np.testing.assert_array_equal(ref.clearance, r.clearance)


def test_bad_headings_raise():
    with pytest.raises(ValueError, match="path headings"):
        ReferencePath(LINE, headings=[0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="path headings"):
        ReferencePath(LINE, headings=[0.0, np.nan])
    with pytest.raises(ValueError, match="path.goal_heading"):
        ReferencePath(LINE, goal_heading=float("inf"))


@pytest.mark.parametrize("kwargs,name", [
    ({"position": [np.nan, 0, 0]}, r"state.position\[0\]"),
    ({"position": [0, 0, np.inf]}, r"state.position\[2\]"),
    ({"position": [0, 0, 0], "yaw": np.nan}, "state.yaw"),
    ({"position": [0, 0, 0], "roll": np.inf}, "state.roll"),
    ({"position": [0, 0, 0], "pitch": np.nan}, "state.pitch"),
])
def test_nan_pose_raises(kwargs, name):
    c = MultiModelPurePursuit(ARTABAN)
    with pytest.raises(ValueError, match=name):
        c.step(RobotState(**kwargs), LINE)


def test_bad_state_shape_raises():
    with pytest.raises(ValueError, match="state.position"):
        RobotState(position=[0.0, 0.0])
    c = MultiModelPurePursuit(ARTABAN)
    st_ = RobotState(position=[0.0, 0.0, 0.0])
    st_.position = [0.0, 0.0]  # reassigned after construction
    with pytest.raises(ValueError, match=r"state.position .*shape \(3,\)"):
        c.step(st_, LINE)
    st_.position = [1.0, 0.0, 0.0]  # a plain list is read on the slow path
    assert c.step(st_, LINE).progress == pytest.approx(1.0)
    st_.yaw = "north"
    with pytest.raises(ValueError, match="state.yaw"):
        c.step(st_, LINE)
    with pytest.raises(ValueError, match="state must be an mmnav.RobotState"):
        c.step((0.0, 0.0, 0.0), LINE)


def test_degenerate_path_of_repeated_points_turns_in_place():
    ref = ReferencePath(np.zeros((3, 3)), goal_heading=1.0)
    cmd = step_once(ARTABAN, [0, 0, 0], path=ref)
    assert cmd.goal_phase and cmd.yaw_rate > 0 and cmd.v == 0.0


def test_wrap_angle_range():
    for a in (-math.pi, math.pi, 3 * math.pi, -3 * math.pi, 0.0, 7.0, -7.0):
        w = wrap_angle(a)
        assert -math.pi < w <= math.pi
        assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-12)


def _advance(state: RobotState, c: Command, dt: float) -> RobotState:
    """One planar kinematic step of the body-frame command (Eqs. 8-13 on flat ground)."""
    cy, sy = math.cos(state.yaw), math.sin(state.yaw)
    p = np.asarray(state.position, dtype=float) + dt * np.array([c.vx * cy - c.vy * sy, c.vx * sy + c.vy * cy, 0.0])
    return RobotState(position=p, yaw=wrap_angle(state.yaw + dt * c.yaw_rate))


def test_paper_preset_is_eq18_at_every_step_with_fixed_lookahead_and_no_omni_yaw() -> None:
    """ControllerConfig.paper(): each step's model is Eq. 18 of that step's
    own heading error and vertical displacement; in omni mode the yaw rate is
    0 (Eqs. 11-13 command none); the lookahead stays L_d next to obstacles."""
    cfg = ControllerConfig.paper()
    assert (cfg.hysteresis, cfg.min_dwell_time, cfg.lookahead_min, cfg.yaw_policy) == (0.0, 0.0, None, "hold")
    assert ControllerConfig.paper(model="omni").model == "omni"
    with pytest.raises(ValueError, match="controller.hysteresis"):
        ControllerConfig.paper(hysteresis=2.0)
    tight = np.where(np.hypot(_L_PATH[:, 0] - 4.0, _L_PATH[:, 1]) < 1.5, 0.3, np.inf)
    near = _drive(cfg, ReferencePath(_L_PATH, clearance=tight))
    assert [c.vx for c in near] == [c.vx for c in _drive(cfg, ReferencePath(_L_PATH))]  # L_d ignores clearance
    shrunk = _drive(dataclasses.replace(cfg, lookahead_min=0.4), ReferencePath(_L_PATH, clearance=tight))
    assert [c.vx for c in shrunk] != [c.vx for c in near]  # (the default shrinks it there)
    for c in near:
        eq18 = "unicycle" if abs(c.delta_psi) < cfg.delta_psi and abs(c.z_disp) < cfg.delta_z else "omni"
        assert c.model == eq18
        if c.model == "omni" and not c.goal_phase:
            assert c.yaw_rate == 0.0
    assert {c.model for c in near} == {"unicycle", "omni"} and near[-1].goal_reached


def _drive(cfg: ControllerConfig, ref: ReferencePath, dt: float = 0.02) -> list[Command]:
    ctrl = MultiModelPurePursuit(ARTABAN, cfg)
    state = RobotState(position=_L_PATH[0].copy(), yaw=0.0)
    out: list[Command] = []
    for _ in range(3000):
        out.append(ctrl.step(state, ref))
        if out[-1].goal_reached:
            break
        state = _advance(state, out[-1], dt)
    return out


# --------------------------------------------------------------------------- recorded regression
def test_rollout_reproduces_the_recorded_doorway_commands() -> None:
    """The controller and the rollout give the commands and poses recorded on the doorway
    reference (guarded plan of seed 0, ``data/record_controller_doorway.py``) to 1e-12: the
    speed work on the per-step path changes no arithmetic.  Rerun the recorder only when the
    control law changes on purpose."""
    import os

    rec = np.load(os.path.join(os.path.dirname(__file__), "data", "controller_doorway.npz"))
    ref = ReferencePath(rec["points"], rec["headings"], float(rec["goal_heading"][0]), rec["clearance"],
                        [tuple(g) for g in rec["guard"]], [tuple(g) for g in rec["exact_turns"]])
    tr = mmnav.rollout(ref, ARTABAN, config=ControllerConfig(), dt=0.02)
    assert tr.status == str(rec["status"][0])
    assert len(tr.t) == len(rec["t"])
    assert tr.model.tolist() == rec["model"].tolist()
    assert {"unicycle", "omni"} <= set(tr.model.tolist()) and ref.guard  # every law and the guard ran
    for name in ("position", "yaw", "body_velocity", "yaw_rate", "progress", "lookahead", "error"):
        np.testing.assert_allclose(getattr(tr, name), rec[name], rtol=0.0, atol=1e-12, err_msg=name)
