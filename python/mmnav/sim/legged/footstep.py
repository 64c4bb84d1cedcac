"""Raibert-style foot placement with velocity feedback, and the swing-foot
trajectory with clearance.  World frame ENU, metres, seconds; arrays hold
the four legs FL, FR, RL, RR."""

from __future__ import annotations

import math

import numpy as np

GRAVITY = 9.81  # [m/s^2]


def rot_z3(yaw: float) -> np.ndarray:
    """(3, 3) rotation about z by ``yaw`` [rad]."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def raibert_foothold(base_xy: np.ndarray, yaw: float, v: np.ndarray, v_des: np.ndarray, yaw_rate_des: float,
                     hip_offsets: np.ndarray, time_to_touchdown: np.ndarray, stance_time: float, height: float,
                     gain: float, max_reach: float) -> np.ndarray:
    """Touchdown points (4, 2) [m] of the feet.

    The hip is carried to where it will be at touchdown by the desired motion
    (``v_des`` (2,) [m/s, world], ``yaw_rate_des`` [rad/s]) over
    ``time_to_touchdown`` (4,) [s]; the foot lands ahead of it by half a
    stance of the measured velocity ``v`` (2,) (the neutral point), plus the
    velocity feedback ``gain * (v - v_des)`` [s] and the centrifugal term
    ``height / (2 g) * v x omega_des``.  The offset from the hip is clipped to
    ``max_reach`` [m].  ``hip_offsets`` (4, 2) [m] body frame.
    """
    t = time_to_touchdown[:, None]
    yaw_td = yaw + yaw_rate_des * time_to_touchdown
    c, s = np.cos(yaw_td), np.sin(yaw_td)
    hx, hy = hip_offsets[:, 0], hip_offsets[:, 1]
    hips = base_xy[None, :] + v_des[None, :] * t + np.column_stack([c * hx - s * hy, s * hx + c * hy])
    centrifugal = 0.5 * height / GRAVITY * np.array([v[1] * yaw_rate_des, -v[0] * yaw_rate_des])
    offset = 0.5 * stance_time * v + gain * (v - v_des) + centrifugal
    norm = float(np.hypot(offset[0], offset[1]))
    if norm > max_reach:
        offset = offset * (max_reach / norm)
    out: np.ndarray = hips + offset[None, :]
    return out


def _smoothstep(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """b(s) = 3 s^2 - 2 s^3 and db/ds."""
    return s * s * (3.0 - 2.0 * s), 6.0 * s * (1.0 - s)


def swing_reference(p0: np.ndarray, p1: np.ndarray, s: np.ndarray, swing_time: float, clearance: float,
                    apex_phase: float = 0.4, xy_window: tuple[float, float] = (0.2, 0.9)) -> tuple[np.ndarray,
                                                                                                 np.ndarray]:
    """Position and velocity (n, 3) of swinging feet at swing phase ``s`` (n,)
    in [0, 1], from lift-off ``p0`` (n, 3) to touchdown ``p1`` (n, 3) [m].

    z rises by a smoothstep to the apex max(p0_z, p1_z) + ``clearance`` [m] at
    ``apex_phase`` and falls by one to p1_z, so the foot clears a step on
    either side by ``clearance``; x, y follow a smoothstep from p0 to p1 within
    ``xy_window`` of the swing, so a foot lifts before it moves (it does not
    push into a riser or an edge it stands against) and is down before it stops.
    """
    s = np.clip(s, 0.0, 1.0)
    w0, w1 = xy_window
    sxy = np.clip((s - w0) / (w1 - w0), 0.0, 1.0)
    b, db = _smoothstep(sxy)
    inside = (s > w0) & (s < w1)
    pos = p0 + (p1 - p0) * b[:, None]
    vel = (p1 - p0) * (np.where(inside, db, 0.0) / ((w1 - w0) * swing_time))[:, None]
    apex = np.maximum(p0[:, 2], p1[:, 2]) + clearance
    rising = s < apex_phase
    u = np.where(rising, s / apex_phase, (s - apex_phase) / (1.0 - apex_phase))
    span = np.where(rising, apex_phase, 1.0 - apex_phase)
    bu, dbu = _smoothstep(u)
    z_from = np.where(rising, p0[:, 2], apex)
    z_to = np.where(rising, apex, p1[:, 2])
    pos[:, 2] = z_from + (z_to - z_from) * bu
    vel[:, 2] = (z_to - z_from) * dbu / (span * swing_time)
    return pos, vel
